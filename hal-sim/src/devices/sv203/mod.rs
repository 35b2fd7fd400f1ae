//! Two Pontech SV203 servo controllers sharing one 9600-baud line (devices.md §1).
//!
//! Time is injected: [`Sv203Pair::feed`] takes each byte with the instant its stop
//! bit would have arrived on the wire, and [`Sv203Pair::poll`] releases the effects
//! (servo moves, reply bytes) whose time has come. A line takes effect when its CR
//! arrives; a `Dn` in a line delays what follows it on that board.

use std::collections::VecDeque;
use std::time::Duration;

use serde::Serialize;

use crate::world::config::Sv203Config;

/// Line rate of the SV203 (devices.md §1: 9600 baud 8N1).
pub const SV203_BAUD: u32 = 9600;
/// Servos per board.
const SERVOS: u8 = 8;
/// RAM address of servo 1's position; servo n is at 50 + n (devices.md §1).
const RAM_SERVO_BASE: usize = 50;
/// Power-up position of every servo (neutral).
const NEUTRAL: u8 = 128;
/// EEPROM size in bytes (addresses 0-8190).
const EEPROM_BYTES: usize = 8191;
/// What `SI` reads with no SPI device attached (MISO pulled up) (assumed).
const SPI_IDLE: u8 = 0xFF;
/// Text answered to `?`, one CR after each line.
const HELP_TEXT: &str =
    "SV203 V1.20 BDn SVn Mn In Dn PSn PCn PTn\rADn SOn SI WRm n RRm WEm n REm ?\r";

/// A servo position that took effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ServoChange {
    /// When it took effect, since power-up.
    pub at: Duration,
    /// Board id.
    pub board: u8,
    /// Servo 1-8.
    pub servo: u8,
    /// New position 0-255.
    pub position: u8,
}

/// Effects released by [`Sv203Pair::poll`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Sv203Output {
    /// Bytes the boards start sending now, in order.
    pub reply: Vec<u8>,
    /// Servo moves, in order.
    pub changes: Vec<ServoChange>,
}

/// Counters of what the pair did with its input.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Sv203Stats {
    /// Lines executed by at least one board.
    pub lines_accepted: u64,
    /// Lines dropped because they began less than the minimum gap, less the slack,
    /// after the last one.
    pub dropped_too_fast: u64,
    /// Lines accepted although they began less than the minimum gap after the last
    /// one, within `sv203.gap_slack_ms` of it.
    pub gap_near_misses: u64,
    /// Lines discarded because they were longer than the limit.
    pub dropped_too_long: u64,
    /// Lines with a character or command the boards do not know (executed up to it).
    pub parse_errors: u64,
    /// Parameters out of range, ignored.
    pub ignored_params: u64,
    /// Reads answered by more than one board at once (garbled on a real line).
    pub read_collisions: u64,
    /// Bytes received.
    pub bytes_received: u64,
    /// Reply bytes produced.
    pub bytes_replied: u64,
    /// Bytes corrupted by fault injection, both directions.
    pub bytes_corrupted: u64,
    /// Bytes dropped by fault injection, both directions.
    pub bytes_dropped: u64,
    /// Bytes garbled because the host set another line rate on its port.
    pub baud_mismatch_bytes: u64,
}

/// One SV203 board.
#[derive(Debug, Clone)]
struct Board {
    id: u8,
    selected: bool,
    servo: Option<u8>,
    ram: [u8; 256],
    eeprom: Vec<u8>,
    pins: u8,
    adc: [u8; 5],
    spi_out: u8,
    /// When the board has finished the last line (CR plus any delays).
    free_at: Option<Duration>,
}

impl Board {
    fn new(id: u8, adc: [u8; 5]) -> Self {
        let mut ram = [0u8; 256];
        ram[RAM_SERVO_BASE + 1..=RAM_SERVO_BASE + usize::from(SERVOS)].fill(NEUTRAL);
        Self {
            id,
            selected: false,
            servo: None,
            ram,
            eeprom: vec![0; EEPROM_BYTES],
            pins: 0,
            adc,
            spi_out: 0,
            free_at: None,
        }
    }
}

/// A command token of a line: its name and its numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Token {
    name: &'static str,
    args: [i64; 2],
}

/// Commands and how many numbers each takes; two-letter names first so `SV` is not `S`.
const COMMANDS: [(&str, u8); 16] = [
    ("BD", 1),
    ("SV", 1),
    ("PS", 1),
    ("PC", 1),
    ("PT", 1),
    ("AD", 1),
    ("SO", 1),
    ("SI", 0),
    ("WR", 2),
    ("RR", 1),
    ("WE", 2),
    ("RE", 1),
    ("M", 1),
    ("I", 1),
    ("D", 1),
    ("?", 0),
];

/// Splits a line (without CR) into tokens; stops at the first thing it cannot read.
fn tokenize(line: &[u8]) -> (Vec<Token>, bool) {
    let mut out = Vec::new();
    let mut i = 0;
    let skip_sep = |i: &mut usize| {
        while *i < line.len() && matches!(line[*i], b' ' | b',' | b'\n' | b'\t') {
            *i += 1;
        }
    };
    loop {
        skip_sep(&mut i);
        if i >= line.len() {
            return (out, true);
        }
        let Some(&(name, nargs)) = COMMANDS
            .iter()
            .find(|(n, _)| line[i..].starts_with(n.as_bytes()))
        else {
            return (out, false);
        };
        i += name.len();
        let mut args = [0i64; 2];
        for (k, arg) in args.iter_mut().enumerate().take(usize::from(nargs)) {
            if k > 0 {
                skip_sep(&mut i);
            }
            let start = i;
            if i < line.len() && line[i] == b'-' {
                i += 1;
            }
            let digits = i;
            while i < line.len() && line[i].is_ascii_digit() && i - digits < 9 {
                i += 1;
            }
            if i == digits {
                return (out, false);
            }
            let text = std::str::from_utf8(&line[start..i]).unwrap_or("x");
            match text.parse::<i64>() {
                Ok(v) => *arg = v,
                Err(_) => return (out, false),
            }
        }
        out.push(Token { name, args });
    }
}

/// An effect waiting for its time.
#[derive(Debug, Clone)]
enum Pending {
    Reply(Vec<u8>),
    Servo(ServoChange),
}

/// The two boards on the shared line.
#[derive(Debug, Clone)]
pub struct Sv203Pair {
    cfg: Sv203Config,
    boards: [Board; 2],
    line: Vec<u8>,
    line_first_byte_at: Option<Duration>,
    pending: VecDeque<(Duration, Pending)>,
    effective: [[u8; SERVOS as usize]; 2],
    stats: Sv203Stats,
}

impl Sv203Pair {
    /// Both boards at power-up: all servos neutral, nothing selected.
    pub fn new(cfg: Sv203Config) -> Self {
        let boards = [
            Board::new(cfg.board_ids[0], cfg.adc[0]),
            Board::new(cfg.board_ids[1], cfg.adc[1]),
        ];
        Self {
            cfg,
            boards,
            line: Vec::with_capacity(64),
            line_first_byte_at: None,
            pending: VecDeque::new(),
            effective: [[NEUTRAL; SERVOS as usize]; 2],
            stats: Sv203Stats::default(),
        }
    }

    /// Time one byte takes on the line (10 bits at 8N1).
    pub fn byte_time() -> Duration {
        Duration::from_nanos(10 * 1_000_000_000 / u64::from(SV203_BAUD))
    }

    /// Takes one byte whose stop bit arrived at `at`.
    pub fn feed(&mut self, byte: u8, at: Duration) {
        self.stats.bytes_received += 1;
        if self.line.is_empty() && self.line_first_byte_at.is_none() {
            self.line_first_byte_at = Some(at);
        }
        if byte != b'\r' {
            // Keep a little past the limit so an over-long line is recognised, not stored.
            if self.line.len() <= self.cfg.max_line_chars {
                self.line.push(byte);
            } else {
                self.line.truncate(self.cfg.max_line_chars + 1);
            }
            return;
        }
        let first = self.line_first_byte_at.take().unwrap_or(at);
        let line = std::mem::take(&mut self.line);
        self.end_of_line(&line, first, at);
        self.line = line;
        self.line.clear();
    }

    fn end_of_line(&mut self, line: &[u8], first_at: Duration, cr_at: Duration) {
        if line.len() > self.cfg.max_line_chars {
            self.stats.dropped_too_long += 1;
            return;
        }
        // The line's first start bit began one byte time before its stop bit arrived.
        let line_start = first_at.saturating_sub(Self::byte_time());
        let gap = Duration::from_secs_f64(self.cfg.min_line_gap_ms / 1000.0);
        let slack = Duration::from_secs_f64(self.cfg.gap_slack_ms / 1000.0);
        let mut executed = false;
        let mut dropped = false;
        let mut near_miss = false;
        let (tokens, clean) = tokenize(line);
        let mut replies = 0;
        for b in 0..2 {
            if let Some(free) = self.boards[b].free_at {
                if line_start < (free + gap).saturating_sub(slack) {
                    dropped = true;
                    continue;
                }
                near_miss |= line_start < free + gap;
            }
            executed = true;
            replies += self.execute(b, &tokens, cr_at);
        }
        if dropped {
            self.stats.dropped_too_fast += 1;
        } else if executed {
            self.stats.lines_accepted += 1;
            if near_miss {
                self.stats.gap_near_misses += 1;
            }
            if !clean {
                self.stats.parse_errors += 1;
            }
        }
        if replies > 1 {
            self.stats.read_collisions += 1;
        }
    }

    /// Runs a line's tokens on board `b`; returns how many reads it answered.
    fn execute(&mut self, b: usize, tokens: &[Token], cr_at: Duration) -> usize {
        let mut at = cr_at;
        let mut reads = 0;
        for t in tokens {
            let board = &mut self.boards[b];
            let [a0, a1] = t.args;
            if t.name == "BD" {
                match u8::try_from(a0) {
                    Ok(id) => board.selected = id == 0 || id == board.id,
                    Err(_) => self.stats.ignored_params += 1,
                }
                continue;
            }
            if !board.selected {
                continue;
            }
            let in_range = |lo: i64, hi: i64, v: i64| (lo..=hi).contains(&v);
            let mut reply: Option<u32> = None;
            let mut moved: Option<(u8, u8)> = None;
            let ok = match t.name {
                "SV" if in_range(1, 8, a0) => {
                    board.servo = Some(a0 as u8);
                    true
                }
                "M" if in_range(0, 255, a0) => {
                    if let Some(s) = board.servo {
                        board.ram[RAM_SERVO_BASE + usize::from(s)] = a0 as u8;
                        moved = Some((s, a0 as u8));
                    }
                    true
                }
                "I" if in_range(-128, 127, a0) => {
                    if let Some(s) = board.servo {
                        let addr = RAM_SERVO_BASE + usize::from(s);
                        let new = i64::from(board.ram[addr]) + a0;
                        // (assumed) a move past 0-255 is out of range and ignored.
                        if in_range(0, 255, new) {
                            board.ram[addr] = new as u8;
                            moved = Some((s, new as u8));
                        } else {
                            self.stats.ignored_params += 1;
                        }
                    }
                    true
                }
                "D" if in_range(1, 65535, a0) => {
                    at += Duration::from_millis(a0 as u64);
                    true
                }
                "PS" | "PC" | "PT" if in_range(1, 8, a0) => {
                    let mask = 1u8 << (a0 - 1);
                    match t.name {
                        "PS" => board.pins |= mask,
                        "PC" => board.pins &= !mask,
                        _ => board.pins ^= mask,
                    }
                    true
                }
                "AD" if in_range(1, 5, a0) => {
                    reply = Some(u32::from(board.adc[(a0 - 1) as usize]));
                    true
                }
                "SO" if in_range(0, 255, a0) => {
                    board.spi_out = a0 as u8;
                    true
                }
                "SI" => {
                    reply = Some(u32::from(SPI_IDLE));
                    true
                }
                "WR" if in_range(0, 255, a0) && in_range(0, 255, a1) => {
                    board.ram[a0 as usize] = a1 as u8;
                    if in_range(RAM_SERVO_BASE as i64 + 1, RAM_SERVO_BASE as i64 + 8, a0) {
                        moved = Some(((a0 - RAM_SERVO_BASE as i64) as u8, a1 as u8));
                    }
                    true
                }
                "RR" if in_range(0, 255, a0) => {
                    reply = Some(u32::from(board.ram[a0 as usize]));
                    true
                }
                "WE" if in_range(0, 8190, a0) && in_range(0, 255, a1) => {
                    board.eeprom[a0 as usize] = a1 as u8;
                    true
                }
                "RE" if in_range(0, 8190, a0) => {
                    reply = Some(u32::from(board.eeprom[a0 as usize]));
                    true
                }
                "?" => {
                    self.pending
                        .push_back((at, Pending::Reply(HELP_TEXT.as_bytes().to_vec())));
                    reads += 1;
                    true
                }
                _ => false,
            };
            if !ok {
                self.stats.ignored_params += 1;
            }
            let id = board.id;
            if let Some(v) = reply {
                self.pending
                    .push_back((at, Pending::Reply(format!("{v}\r").into_bytes())));
                reads += 1;
            }
            if let Some((servo, position)) = moved {
                self.pending.push_back((
                    at,
                    Pending::Servo(ServoChange {
                        at,
                        board: id,
                        servo,
                        position,
                    }),
                ));
            }
        }
        self.boards[b].free_at = Some(at);
        reads
    }

    /// Releases every effect due at or before `now`, in order.
    pub fn poll(&mut self, now: Duration) -> Sv203Output {
        let mut out = Sv203Output::default();
        // Effects of one line are pushed board by board; release in time order.
        self.pending.make_contiguous().sort_by_key(|(at, _)| *at);
        while self.pending.front().is_some_and(|(at, _)| *at <= now) {
            let Some((_, p)) = self.pending.pop_front() else {
                break;
            };
            match p {
                Pending::Reply(bytes) => {
                    self.stats.bytes_replied += bytes.len() as u64;
                    out.reply.extend_from_slice(&bytes);
                }
                Pending::Servo(c) => {
                    if let Some(b) = self.board_index(c.board) {
                        self.effective[b][usize::from(c.servo - 1)] = c.position;
                    }
                    out.changes.push(c);
                }
            }
        }
        out
    }

    /// When the next pending effect is due, if any.
    pub fn next_deadline(&self) -> Option<Duration> {
        self.pending.iter().map(|(at, _)| *at).min()
    }

    fn board_index(&self, id: u8) -> Option<usize> {
        self.boards.iter().position(|b| b.id == id)
    }

    /// Position servo `servo` (1-8) of board `board` (its id) holds now.
    pub fn servo_position(&self, board: u8, servo: u8) -> Option<u8> {
        let b = self.board_index(board)?;
        (1..=SERVOS)
            .contains(&servo)
            .then(|| self.effective[b][usize::from(servo - 1)])
    }

    /// Positions of both boards' servos, `[board index][servo - 1]`, in board-id order
    /// of the configuration.
    pub fn positions(&self) -> [[u8; 8]; 2] {
        self.effective
    }

    /// Output pin states of board `board` (bit n-1 = pin n).
    pub fn pins(&self, board: u8) -> Option<u8> {
        self.board_index(board).map(|b| self.boards[b].pins)
    }

    /// What the pair has counted.
    pub fn stats(&self) -> Sv203Stats {
        self.stats
    }

    pub(crate) fn stats_mut(&mut self) -> &mut Sv203Stats {
        &mut self.stats
    }
}

#[cfg(test)]
mod tests;

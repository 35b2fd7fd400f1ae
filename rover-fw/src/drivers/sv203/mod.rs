//! Pontech SV203 servo boards on one RS-232 line (devices.md §1).
//!
//! [`Sv203`] owns the serial line: it packs commands into lines of at most 20
//! characters, keeps the ~3 ms gap a board needs after each line, and reads the
//! answers of `AD`, `RR`, `RE`, `SI` and `?` with a deadline. [`OutputScheduler`]
//! sits above it in the control loop and decides which servo targets go out each
//! cycle so the line is never asked for more than it carries.

mod command;
mod error;
mod scheduler;
mod types;

pub use command::{
    Command, EEPROM_MAX_ADDRESS, LINE_END, Line, LineFull, MAX_LINE_CHARS, SERVO_POSITION_RAM_BASE,
};
pub use error::Sv203Error;
pub use scheduler::{OutputScheduler, SchedulerConfig, SchedulerStats, StepReport};
pub use types::{
    BoardId, DriveCalibration, ServoAddress, ServoId, ServoPosition, SpeedLevel, SteeringAngle,
    SteeringCalibration,
};

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{Read, Write};

use super::nb_io::{self, Deadline, ReadFailure};

/// Factory baud rate of the board (devices.md §1).
pub const DEFAULT_BAUD: u32 = 9600;
/// Gap kept between two lines, µs: devices.md §1 says a board needs about 3 ms;
/// 0.5 ms more absorbs the timing jitter of the OS and the UART.
pub const DEFAULT_LINE_GAP_US: u32 = 3_500;
/// Sent before the next line after a write failed or the line was reopened:
/// more than [`MAX_LINE_CHARS`] separators, then CR. Whatever part of a cut line
/// the boards hold, with this it makes a line too long to run, which they discard
/// whole (devices.md §1, assumed), so the cut line can neither run on its own nor
/// join the next line into a wrong command. A lone CR would run the fragment:
/// `BD2SV1M1` cut from `BD2SV1M128` steers to position 1.
pub const LINE_BREAK: [u8; MAX_LINE_CHARS + 2] = {
    let mut bytes = [b' '; MAX_LINE_CHARS + 2];
    bytes[MAX_LINE_CHARS + 1] = LINE_END;
    bytes
};
/// Bits per character on the wire: start, 8 data, stop (8N1).
pub const BITS_PER_CHAR: u32 = 10;
/// Longest decimal answer the boards send (`8190`-style values and A/D counts).
const MAX_REPLY_DIGITS: usize = 5;
/// Most bytes one decimal answer may take, leading LFs and the CR included: a
/// line that keeps sending LFs must not hold a read past its timeout.
const MAX_REPLY_BYTES: usize = MAX_REPLY_DIGITS + 4;
/// Longest help text kept, bytes.
const MAX_HELP_BYTES: usize = 2048;

/// Line settings of the servo boards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sv203Config {
    /// Baud rate of the line (9600).
    pub baud: u32,
    /// Gap kept after every line so the board can process it, µs.
    pub line_gap_us: u32,
    /// How long a read waits for the answer, µs.
    pub read_timeout_us: u32,
    /// Poll interval while waiting for an answer byte, µs.
    pub poll_us: u32,
    /// Highest drive level allowed without `allow_unsafe_speed` (6 of 10 are safe).
    pub max_safe_level: u8,
    /// Lets levels above `max_safe_level` through; for bench tests with the wheels off the ground.
    pub allow_unsafe_speed: bool,
}

impl Default for Sv203Config {
    fn default() -> Self {
        Self {
            baud: DEFAULT_BAUD,
            line_gap_us: DEFAULT_LINE_GAP_US,
            read_timeout_us: 100_000,
            poll_us: 500,
            max_safe_level: 6,
            allow_unsafe_speed: false,
        }
    }
}

impl Sv203Config {
    /// Time one character takes on the wire, µs.
    pub fn char_time_us(&self) -> f64 {
        f64::from(BITS_PER_CHAR) * 1e6 / f64::from(self.baud.max(1))
    }

    /// Time a line of `chars` characters (CR included) holds the line, gap included, µs.
    pub fn line_cost_us(&self, chars: usize) -> f64 {
        chars as f64 * self.char_time_us() + f64::from(self.line_gap_us)
    }

    /// Checks a drive level against the safe limit.
    pub fn check_speed<E>(&self, level: SpeedLevel) -> Result<SpeedLevel, Sv203Error<E>> {
        if level.magnitude() > self.max_safe_level && !self.allow_unsafe_speed {
            return Err(Sv203Error::UnsafeSpeed {
                level: level.magnitude(),
                limit: self.max_safe_level,
            });
        }
        Ok(level)
    }
}

/// Counters of what went over the line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sv203Stats {
    /// Lines written.
    pub lines: u64,
    /// Characters written, CRs included.
    pub chars: u64,
    /// [`LINE_BREAK`]s sent after a failed write or a reopen (also in `lines`).
    pub line_breaks: u64,
}

/// The servo boards on one serial line.
pub struct Sv203<S, D> {
    serial: S,
    delay: D,
    config: Sv203Config,
    /// Board the line last selected; `None` at power-up and after any write error,
    /// read timeout or bus error (a board that did not answer may have been
    /// re-powered or replugged, and then has nothing selected).
    selected: Option<BoardId>,
    /// Whether the boards may hold part of a line (a write failed, or the line was
    /// reopened): [`LINE_BREAK`] goes out before the next line.
    line_broken: bool,
    stats: Sv203Stats,
}

impl<S, D> Sv203<S, D> {
    /// Takes the serial line and a delay. Nothing is sent until the first command.
    pub fn new(serial: S, delay: D, config: Sv203Config) -> Self {
        Self {
            serial,
            delay,
            config,
            selected: None,
            line_broken: false,
            stats: Sv203Stats::default(),
        }
    }

    /// Gives the serial line and the delay back.
    pub fn release(self) -> (S, D) {
        (self.serial, self.delay)
    }

    /// The line settings.
    pub fn config(&self) -> &Sv203Config {
        &self.config
    }

    /// What has gone over the line so far.
    pub fn stats(&self) -> Sv203Stats {
        self.stats
    }

    /// The serial line, for a caller that needs to reopen it.
    pub fn serial_mut(&mut self) -> &mut S {
        &mut self.serial
    }

    /// Forgets which board is selected, so the next line restates it; call it
    /// after reopening the line. The next line is also preceded by
    /// [`LINE_BREAK`], in case the boards hold part of a line.
    pub fn forget_selection(&mut self) {
        self.selected = None;
        self.line_broken = true;
    }

    /// A write failed or the port failed: the boards may hold part of a line and
    /// a reopened port may face boards that restarted.
    fn line_failed(&mut self) {
        self.selected = None;
        self.line_broken = true;
    }
}

impl<S, D> Sv203<S, D>
where
    S: Read<u8> + Write<u8>,
    D: DelayNs,
{
    /// Sends one line, then waits for it to leave the wire and for the board's gap.
    ///
    /// The wait is computed from the baud rate rather than from the UART draining,
    /// so lines cannot pile up in an OS buffer whatever the port is.
    pub fn send_line(&mut self, line: &Line) -> Result<(), Sv203Error<S::Error>> {
        if line.is_empty() {
            return Ok(());
        }
        if self.line_broken {
            self.write_line_bytes(&LINE_BREAK)?;
            self.line_broken = false;
            self.stats.line_breaks += 1;
        }
        self.write_line_bytes(&line.wire_bytes())?;
        self.note_selection(line);
        Ok(())
    }

    /// Writes one line's bytes, then waits for its wire time and the board's gap.
    fn write_line_bytes(&mut self, bytes: &[u8]) -> Result<(), Sv203Error<S::Error>> {
        let mut deadline = Deadline::new(self.config.read_timeout_us, self.config.poll_us);
        let written = nb_io::write_all(&mut self.serial, &mut self.delay, &mut deadline, bytes);
        if let Err(failure) = written {
            self.line_failed();
            return Err(match failure {
                ReadFailure::Bus(e) => Sv203Error::Serial(e),
                ReadFailure::Timeout => Sv203Error::WriteTimeout,
            });
        }
        self.stats.lines += 1;
        self.stats.chars += bytes.len() as u64;
        let wait_us = self.config.line_cost_us(bytes.len()).ceil() as u32;
        self.delay.delay_us(wait_us);
        Ok(())
    }

    /// Sends commands packed into as few lines as the 20-character limit allows,
    /// in order; returns how many lines went out.
    pub fn send(&mut self, commands: &[Command]) -> Result<usize, Sv203Error<S::Error>> {
        if let Some(bad) = commands.iter().find(|c| !c.in_range()) {
            return Err(Sv203Error::OutOfRange { command: *bad });
        }
        let mut line = Line::new();
        let mut lines = 0;
        for &command in commands {
            if line.push(command).is_err() {
                self.send_line(&line)?;
                lines += 1;
                line = Line::new();
                line.push(command)
                    .map_err(|LineFull| Sv203Error::LineTooLong)?;
            }
        }
        if !line.is_empty() {
            self.send_line(&line)?;
            lines += 1;
        }
        Ok(lines)
    }

    /// Moves several servos, packing `SVn Mp` pairs into full lines; each line
    /// starts with its board and restates it when it changes; returns how many
    /// lines went out.
    pub fn move_servos(
        &mut self,
        moves: &[(ServoAddress, ServoPosition)],
    ) -> Result<usize, Sv203Error<S::Error>> {
        let mut lines = 0;
        let mut line = Line::new();
        // Every line that moves a servo names its board: if a line is lost on the
        // wire, the next one still cannot move a servo of the wrong board.
        let mut board = None;
        for &(address, position) in moves {
            let pair = [Command::SelectServo(address.servo), Command::Move(position)];
            let select = Command::SelectBoard(address.board);
            let fits = if board != Some(address.board) {
                line.fits(&[select, pair[0], pair[1]])
            } else {
                line.fits(&pair)
            };
            if !fits {
                self.send_line(&line)?;
                lines += 1;
                line = Line::new();
                board = None;
            }
            if board != Some(address.board) {
                push_all(&mut line, &[select])?;
                board = Some(address.board);
            }
            push_all(&mut line, &pair)?;
        }
        if !line.is_empty() {
            self.send_line(&line)?;
            lines += 1;
        }
        Ok(lines)
    }

    /// Moves one servo to an absolute position.
    pub fn move_servo(
        &mut self,
        address: ServoAddress,
        position: ServoPosition,
    ) -> Result<(), Sv203Error<S::Error>> {
        self.move_servos(&[(address, position)]).map(drop)
    }

    /// Moves one servo by a signed step (`I`).
    pub fn move_relative(
        &mut self,
        address: ServoAddress,
        step: i8,
    ) -> Result<(), Sv203Error<S::Error>> {
        // Self-contained like every moving line: board, servo, step.
        self.send(&[
            Command::SelectBoard(address.board),
            Command::SelectServo(address.servo),
            Command::MoveRelative(step),
        ])
        .map(drop)
    }

    /// Drives a wheel servo at a speed level, refusing unsafe levels unless configured.
    pub fn set_speed(
        &mut self,
        address: ServoAddress,
        level: SpeedLevel,
        calibration: &DriveCalibration,
    ) -> Result<(), Sv203Error<S::Error>> {
        let level = self.config.check_speed(level)?;
        self.move_servo(address, calibration.position(level))
    }

    /// Turns a steering servo to an angle; a NaN or infinite angle is refused.
    pub fn set_steering(
        &mut self,
        address: ServoAddress,
        angle: SteeringAngle,
        calibration: &SteeringCalibration,
    ) -> Result<(), Sv203Error<S::Error>> {
        let position = calibration
            .try_position(angle)
            .ok_or(Sv203Error::NonFiniteAngle)?;
        self.move_servo(address, position)
    }

    /// Runs commands on one board (`BDn` restated when needed).
    pub fn on_board(
        &mut self,
        board: BoardId,
        commands: &[Command],
    ) -> Result<(), Sv203Error<S::Error>> {
        let mut all: heapless::Vec<Command, 8> = heapless::Vec::new();
        if self.selected != Some(board) {
            let _ = all.push(Command::SelectBoard(board));
        }
        all.extend_from_slice(commands)
            .map_err(|_| Sv203Error::LineTooLong)?;
        self.send(&all).map(drop)
    }

    /// Reads A/D channel 1..=5 of a board (`AD`), raw counts.
    pub fn read_adc(&mut self, board: BoardId, channel: u8) -> Result<u16, Sv203Error<S::Error>> {
        self.query(board, Command::ReadAdc(channel))
    }

    /// Reads a RAM byte of a board (`RR`).
    pub fn read_ram(&mut self, board: BoardId, address: u8) -> Result<u8, Sv203Error<S::Error>> {
        let value = self.query(board, Command::RamRead(address))?;
        u8::try_from(value).map_err(|_| Sv203Error::BadReply { board: board.0 })
    }

    /// Reads an EEPROM byte of a board (`RE`).
    pub fn read_eeprom(
        &mut self,
        board: BoardId,
        address: u16,
    ) -> Result<u8, Sv203Error<S::Error>> {
        let value = self.query(board, Command::EepromRead(address))?;
        u8::try_from(value).map_err(|_| Sv203Error::BadReply { board: board.0 })
    }

    /// Shifts one SPI byte in (`SI`).
    pub fn spi_in(&mut self, board: BoardId) -> Result<u8, Sv203Error<S::Error>> {
        let value = self.query(board, Command::SpiIn)?;
        u8::try_from(value).map_err(|_| Sv203Error::BadReply { board: board.0 })
    }

    /// The position a servo holds now, from its RAM copy (`RR 50+n`).
    pub fn servo_position(
        &mut self,
        address: ServoAddress,
    ) -> Result<ServoPosition, Sv203Error<S::Error>> {
        let ram = SERVO_POSITION_RAM_BASE + address.servo.get();
        self.read_ram(address.board, ram).map(ServoPosition)
    }

    /// Writes a RAM byte (`WR`); RAM 51..=58 are the servo positions.
    pub fn write_ram(
        &mut self,
        board: BoardId,
        address: u8,
        value: u8,
    ) -> Result<(), Sv203Error<S::Error>> {
        self.on_board(board, &[Command::RamWrite(address, value)])
    }

    /// Writes an EEPROM byte (`WE`).
    pub fn write_eeprom(
        &mut self,
        board: BoardId,
        address: u16,
        value: u8,
    ) -> Result<(), Sv203Error<S::Error>> {
        self.on_board(board, &[Command::EepromWrite(address, value)])
    }

    /// Asks the board to wait `ms` before its next command (`D`).
    pub fn board_delay(&mut self, board: BoardId, ms: u16) -> Result<(), Sv203Error<S::Error>> {
        self.on_board(board, &[Command::Delay(ms)])
    }

    /// Sets (`PS`), clears (`PC`) or toggles (`PT`) an output pin: pass the command.
    pub fn pin(&mut self, board: BoardId, command: Command) -> Result<(), Sv203Error<S::Error>> {
        match command {
            Command::PinSet(_) | Command::PinClear(_) | Command::PinToggle(_) => {
                self.on_board(board, &[command])
            }
            other => Err(Sv203Error::OutOfRange { command: other }),
        }
    }

    /// Shifts one SPI byte out (`SO`).
    pub fn spi_out(&mut self, board: BoardId, byte: u8) -> Result<(), Sv203Error<S::Error>> {
        self.on_board(board, &[Command::SpiOut(byte)])
    }

    /// The board's help text (`?`), read until the board falls silent.
    pub fn help(&mut self, board: BoardId) -> Result<String, Sv203Error<S::Error>> {
        let text = self.read_help(board);
        self.forget_selection_on_error(&text);
        text
    }

    fn read_help(&mut self, board: BoardId) -> Result<String, Sv203Error<S::Error>> {
        self.start_query(board, Command::Help)?;
        let mut text = Vec::new();
        let mut deadline = Deadline::new(self.config.read_timeout_us, self.config.poll_us);
        while text.len() < MAX_HELP_BYTES {
            match nb_io::read_byte(&mut self.serial, &mut self.delay, &mut deadline) {
                Ok(byte) => {
                    text.push(byte);
                    // Once it has started, a pause of a few characters ends the text.
                    let quiet = (self.config.char_time_us() * 20.0) as u32;
                    deadline = Deadline::new(quiet.max(self.config.poll_us), self.config.poll_us);
                }
                Err(ReadFailure::Timeout) if !text.is_empty() => break,
                Err(ReadFailure::Timeout) => {
                    return Err(self.timeout(board));
                }
                Err(ReadFailure::Bus(e)) => return Err(Sv203Error::Serial(e)),
            }
        }
        Ok(String::from_utf8_lossy(&text).into_owned())
    }

    /// Sends one read command to one board and parses its decimal answer.
    fn query(&mut self, board: BoardId, command: Command) -> Result<u16, Sv203Error<S::Error>> {
        let value = self.read_answer(board, command);
        self.forget_selection_on_error(&value);
        value
    }

    /// A read that failed on the line leaves the selection unknown: the next
    /// command restates `BDn` rather than trust a board that may have restarted.
    fn forget_selection_on_error<T>(&mut self, result: &Result<T, Sv203Error<S::Error>>) {
        match result {
            // The port closes on a bus error and is reopened on next use.
            Err(Sv203Error::Serial(_)) => self.line_failed(),
            Err(Sv203Error::Timeout { .. } | Sv203Error::BadReply { .. }) => self.selected = None,
            _ => {}
        }
    }

    fn read_answer(
        &mut self,
        board: BoardId,
        command: Command,
    ) -> Result<u16, Sv203Error<S::Error>> {
        self.start_query(board, command)?;
        let mut deadline = Deadline::new(self.config.read_timeout_us, self.config.poll_us);
        let mut value: u32 = 0;
        let mut digits = 0;
        for _ in 0..MAX_REPLY_BYTES {
            let byte = match nb_io::read_byte(&mut self.serial, &mut self.delay, &mut deadline) {
                Ok(byte) => byte,
                Err(ReadFailure::Timeout) => return Err(self.timeout(board)),
                Err(ReadFailure::Bus(e)) => return Err(Sv203Error::Serial(e)),
            };
            match byte {
                b'0'..=b'9' if digits < MAX_REPLY_DIGITS => {
                    value = value * 10 + u32::from(byte - b'0');
                    digits += 1;
                }
                LINE_END if digits > 0 => {
                    return u16::try_from(value)
                        .map_err(|_| Sv203Error::BadReply { board: board.0 });
                }
                // Some firmware sends CR LF; a leading LF belongs to the previous answer.
                b'\n' if digits == 0 => {}
                _ => return Err(Sv203Error::BadReply { board: board.0 }),
            }
        }
        Err(Sv203Error::BadReply { board: board.0 })
    }

    fn start_query(
        &mut self,
        board: BoardId,
        command: Command,
    ) -> Result<(), Sv203Error<S::Error>> {
        // devices.md §1 (assumed): two boards answering at once would garble both.
        if board.is_broadcast() {
            return Err(Sv203Error::BroadcastRead);
        }
        // A late answer to an earlier, timed-out read must not be taken for this one.
        nb_io::drain_input(&mut self.serial, 256).map_err(Sv203Error::Serial)?;
        self.on_board(board, &[command])
    }

    fn timeout(&self, board: BoardId) -> Sv203Error<S::Error> {
        Sv203Error::Timeout {
            board: board.0,
            timeout_ms: self.config.read_timeout_us / 1000,
        }
    }

    fn note_selection(&mut self, line: &Line) {
        // The last `BDn` on the line is what the boards keep selected.
        let text = line.as_str();
        if let Some(at) = text.rfind("BD") {
            let digits: String = text[at + 2..]
                .chars()
                .take_while(char::is_ascii_digit)
                .collect();
            self.selected = digits.parse().ok().map(BoardId);
        }
    }
}

fn push_all<E>(line: &mut Line, commands: &[Command]) -> Result<(), Sv203Error<E>> {
    for &command in commands {
        line.push(command)
            .map_err(|LineFull| Sv203Error::LineTooLong)?;
    }
    Ok(())
}

#[cfg(test)]
mod mapping_tests;
#[cfg(test)]
mod tests;

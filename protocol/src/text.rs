//! The thesis's text framing (`spec/protocol.md`, "Framing", 2), for legacy agents.
//!
//! A frame is a 10-byte ASCII header `%06d %02d\n` (data length, message type) and the
//! data: the message's fields in table order, separated by single spaces, reals with
//! exactly three decimals, integers plain, flags `1`/`0`, names upper-case. There is no
//! envelope: the connection says who is speaking. The type numbers are the thesis's
//! where it had the message; the others are ours:
//!
//! | dir | type | message | data |
//! |---|---|---|---|
//! | to agent | 00 | Goto | `x y` |
//! | to agent | 01 | Execute | `TYPE task` |
//! | to agent | 03 | Stop | (none) |
//! | to agent | 04 | ApprovalRequest | `task image` |
//! | to agent | 05 | Schedule | per action `KIND task\|- x y start end` |
//! | to agent | 06 | Heartbeat | `time_ms` |
//! | to agent | 07 | Welcome | reserved: sessions need signatures, so never sent |
//! | to executive | 00 | Update | `x y heading speed energy` [+ `disabled require_help HELP`] |
//! | to executive | 01 | TaskCompletion | `TYPE task 1`, or `TYPE task 0 reason...` |
//! | to executive | 02 | Arrived | `x y` |
//! | to executive | 04 | Image | `image index count total_len hex\|-` |
//! | to executive | 05 | Answer | `task 1\|0` |
//! | to executive | 06 | Hello | `name KIND version COMPETENCE...` (never with a nonce) |
//!
//! `HELP` is `EMERGENCY`, a competence name, or `NONE` when no help type is set.

use core::fmt::Write as _;
use core::marker::PhantomData;

use heapless::Vec;

use crate::drops::{DropReason, DropStats};
use crate::frame::EncodeError;

mod fields;
mod messages;

pub use fields::Fields;

/// Header bytes: six digits, a space, two digits, `\n`.
pub const HEADER_LEN: usize = 10;
/// Largest data length the header can express.
pub const MAX_DATA_LEN: usize = 999_999;
/// Largest data length this decoder buffers; longer frames are skipped and counted.
pub const MAX_TEXT_DATA: usize = 1024;
/// Largest complete text frame this crate produces.
pub const MAX_TEXT_FRAME: usize = HEADER_LEN + MAX_TEXT_DATA;

/// A message that has a text form in one direction of the link.
pub trait TextMessage: Sized {
    /// The two-digit message type.
    fn type_id(&self) -> u8;
    /// Writes the data fields.
    fn write_data(&self, out: &mut Fields<'_>) -> Result<(), EncodeError>;
    /// Parses the data of a frame of type `type_id`; `None` when it is not valid.
    fn parse(type_id: u8, data: &str) -> Option<Self>;
}

/// Encodes `message` as one text frame into `out`; returns the bytes written.
pub fn encode<M: TextMessage>(message: &M, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut data: heapless::String<MAX_TEXT_DATA> = heapless::String::new();
    message.write_data(&mut Fields::new(&mut data))?;
    let total = HEADER_LEN + data.len();
    let out = out.get_mut(..total).ok_or(EncodeError::BufferTooSmall)?;
    let mut header: heapless::String<HEADER_LEN> = heapless::String::new();
    writeln!(header, "{:06} {:02}", data.len(), message.type_id())
        .map_err(|_| EncodeError::TooLong)?;
    out[..HEADER_LEN].copy_from_slice(header.as_bytes());
    out[HEADER_LEN..].copy_from_slice(data.as_bytes());
    Ok(total)
}

/// Parses a complete header into (data length, message type).
pub fn parse_header(header: &[u8]) -> Result<(usize, u8), DropReason> {
    if header.len() != HEADER_LEN || !header_prefix_ok(header) {
        return Err(DropReason::BadHeader);
    }
    let num = |bytes: &[u8]| {
        bytes
            .iter()
            .fold(0usize, |n, b| n * 10 + usize::from(b - b'0'))
    };
    // Two digits always fit a u8.
    let type_id = u8::try_from(num(&header[7..9])).map_err(|_| DropReason::BadHeader)?;
    Ok((num(&header[..6]), type_id))
}

/// True when `prefix` can still become a valid header.
fn header_prefix_ok(prefix: &[u8]) -> bool {
    prefix.iter().enumerate().all(|(i, &b)| match i {
        0..=5 | 7 | 8 => b.is_ascii_digit(),
        6 => b == b' ',
        9 => b == b'\n',
        _ => false,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Header,
    Data { len: usize, type_id: u8 },
    Skip { left: usize },
}

/// Streaming decoder of the text framing for one direction of a link.
///
/// After a bad header it hunts byte by byte for the next valid one, counting one
/// `BadHeader` drop per run of garbage; a frame longer than [`MAX_TEXT_DATA`] is
/// skipped by its stated length and counted as `TooLong`.
#[derive(Debug)]
pub struct TextDecoder<M> {
    header: Vec<u8, HEADER_LEN>,
    data: Vec<u8, MAX_TEXT_DATA>,
    state: State,
    hunting: bool,
    /// The end of the last frame's data, kept until the next header starts well: a
    /// corrupted length that was slightly too long swallows the next header's start
    /// and can still leave data that parses.
    last_tail: Vec<u8, { HEADER_LEN - 1 }>,
    stats: DropStats,
    _message: PhantomData<fn() -> M>,
}

impl<M: TextMessage> Default for TextDecoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: TextMessage> TextDecoder<M> {
    /// A decoder waiting for a header.
    pub fn new() -> Self {
        Self {
            header: Vec::new(),
            data: Vec::new(),
            state: State::Header,
            hunting: false,
            last_tail: Vec::new(),
            stats: DropStats::default(),
            _message: PhantomData,
        }
    }

    /// Takes one byte; returns a message when it completed a good frame.
    pub fn push(&mut self, byte: u8) -> Option<M> {
        match self.state {
            State::Header => self.push_header(byte),
            State::Data { .. } | State::Skip { .. } if byte == b'\n' => self.resync_at_newline(),
            State::Data { len, type_id } => {
                // Capacity is MAX_TEXT_DATA and len <= MAX_TEXT_DATA, so this fits.
                let _ = self.data.push(byte);
                if self.data.len() == len {
                    self.state = State::Header;
                    return self.finish(type_id);
                }
                None
            }
            State::Skip { left } => {
                if self.header.is_full() {
                    self.header.remove(0);
                }
                let _ = self.header.push(byte);
                self.state = if left <= 1 {
                    self.header.clear();
                    State::Header
                } else {
                    State::Skip { left: left - 1 }
                };
                None
            }
        }
    }

    /// Data never holds a newline, so one inside a frame means its header lied (a
    /// corrupted length): the frame is dropped and the bytes ending at the newline are
    /// tried as the next header.
    fn resync_at_newline(&mut self) -> Option<M> {
        let mut tail: Vec<u8, HEADER_LEN> = Vec::new();
        let recent: &[u8] = match self.state {
            State::Skip { .. } => &self.header,
            _ => {
                self.stats.record(DropReason::Undecodable);
                &self.data
            }
        };
        let from = recent.len().saturating_sub(HEADER_LEN - 1);
        let _ = tail.extend_from_slice(&recent[from..]);
        let _ = tail.push(b'\n');
        self.data.clear();
        self.header.clear();
        self.state = State::Header;
        // Already counted: the garbage run belongs to the dropped frame.
        self.hunting = true;
        let mut out = None;
        for b in tail {
            out = self.push_header(b);
        }
        out
    }

    /// Takes a chunk of bytes and hands every good message in it to `on_message`.
    pub fn feed(&mut self, bytes: &[u8], mut on_message: impl FnMut(M)) {
        for &b in bytes {
            if let Some(m) = self.push(b) {
                on_message(m);
            }
        }
    }

    /// The drop counters so far.
    pub fn stats(&self) -> DropStats {
        self.stats
    }

    /// True while the decoder is looking for the next header: after a bad header, a
    /// frame that did not parse or a newline inside data. A server that treats only a
    /// bad header as fatal watches the [`DropReason::BadHeader`] count instead.
    pub fn is_hunting(&self) -> bool {
        self.hunting
    }

    /// True while a header has been accepted and its data is still arriving: the next
    /// bytes are taken as that frame's data, whatever they are (the framing has no
    /// checksum to tell). An overlong frame being skipped does not count.
    pub fn is_reading_data(&self) -> bool {
        matches!(self.state, State::Data { .. })
    }

    fn push_header(&mut self, byte: u8) -> Option<M> {
        // Capacity is HEADER_LEN and the header is parsed as soon as it is full.
        let _ = self.header.push(byte);
        if !header_prefix_ok(&self.header) {
            if !self.hunting {
                self.stats.record(DropReason::BadHeader);
                self.hunting = true;
                if !self.last_tail.is_empty() {
                    return self.rescan_with_last_tail();
                }
            }
            // Slide the window until what is left could start a header again.
            while !header_prefix_ok(&self.header) {
                self.header.remove(0);
            }
            return None;
        }
        if self.header.len() < HEADER_LEN {
            return None;
        }
        let parsed = parse_header(&self.header);
        self.header.clear();
        self.last_tail.clear();
        let Ok((len, type_id)) = parsed else {
            return None;
        };
        self.hunting = false;
        if len > MAX_TEXT_DATA {
            self.stats.record(DropReason::TooLong);
            self.state = State::Skip { left: len };
            return None;
        }
        self.data.clear();
        if len == 0 {
            return self.finish(type_id);
        }
        self.state = State::Data { len, type_id };
        None
    }

    /// Hunts for a header in the last frame's tail followed by the bytes since.
    fn rescan_with_last_tail(&mut self) -> Option<M> {
        let mut bytes: Vec<u8, { 2 * HEADER_LEN }> = Vec::new();
        let _ = bytes.extend_from_slice(&self.last_tail);
        let _ = bytes.extend_from_slice(&self.header);
        self.last_tail.clear();
        self.header.clear();
        let mut out = None;
        for b in bytes {
            out = out.or(self.push_header(b));
        }
        out
    }

    fn finish(&mut self, type_id: u8) -> Option<M> {
        let parsed = core::str::from_utf8(&self.data)
            .ok()
            .and_then(|data| M::parse(type_id, data));
        if parsed.is_some() {
            let from = self.data.len().saturating_sub(HEADER_LEN - 1);
            self.last_tail.clear();
            let _ = self.last_tail.extend_from_slice(&self.data[from..]);
            self.data.clear();
            return parsed;
        }
        self.stats.record(DropReason::Undecodable);
        // A corrupted length that was too long swallowed the start of the next header:
        // rescan the data for it. Data holds no newline, so no whole header hides in it,
        // only the start of one at its end.
        let data = core::mem::take(&mut self.data);
        self.hunting = true;
        for b in data {
            let _ = self.push_header(b);
        }
        None
    }
}

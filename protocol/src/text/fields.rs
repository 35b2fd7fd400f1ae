//! Writing and reading the space-separated fields of the text framing.

use core::fmt::Write as _;
use core::str::Split;

use crate::frame::EncodeError;
use crate::message::Name;

use super::MAX_TEXT_DATA;

/// Writes fields separated by single spaces, in the thesis's formats.
pub struct Fields<'a> {
    out: &'a mut heapless::String<MAX_TEXT_DATA>,
    first: bool,
}

impl<'a> Fields<'a> {
    /// Writes into `out`, which should be empty.
    pub fn new(out: &'a mut heapless::String<MAX_TEXT_DATA>) -> Self {
        Self { out, first: true }
    }

    fn separate(&mut self) -> Result<(), EncodeError> {
        if !self.first {
            self.out.push(' ').map_err(|_| EncodeError::TooLong)?;
        }
        self.first = false;
        Ok(())
    }

    /// A real with exactly three decimals.
    pub fn real(&mut self, v: f32) -> Result<(), EncodeError> {
        if !v.is_finite() {
            return Err(EncodeError::NonFinite);
        }
        self.separate()?;
        write!(self.out, "{v:.3}").map_err(|_| EncodeError::TooLong)
    }

    /// A plain unsigned integer.
    pub fn int(&mut self, v: u64) -> Result<(), EncodeError> {
        self.separate()?;
        write!(self.out, "{v}").map_err(|_| EncodeError::TooLong)
    }

    /// A flag, `1` or `0`.
    pub fn flag(&mut self, v: bool) -> Result<(), EncodeError> {
        self.word(if v { "1" } else { "0" })
    }

    /// A name: non-empty, no whitespace.
    pub fn name(&mut self, v: &str) -> Result<(), EncodeError> {
        if v.is_empty() || v.chars().any(char::is_whitespace) {
            return Err(EncodeError::BadField);
        }
        self.word(v)
    }

    /// Free text that runs to the end of the data (a failure reason); may be empty.
    pub fn tail(&mut self, v: &str) -> Result<(), EncodeError> {
        // A newline would end the frame early for a legacy reader's line logic and
        // for this crate's resynchronisation.
        if v.contains(['\n', '\r']) {
            return Err(EncodeError::BadField);
        }
        if v.is_empty() {
            return Ok(());
        }
        self.word(v)
    }

    /// A word written as it is.
    pub fn word(&mut self, v: &str) -> Result<(), EncodeError> {
        self.separate()?;
        self.out.push_str(v).map_err(|_| EncodeError::TooLong)
    }
}

/// Reads fields separated by single spaces.
pub(crate) struct Reader<'a> {
    data: &'a str,
    fields: Split<'a, char>,
    consumed: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(data: &'a str) -> Self {
        Self {
            data,
            fields: data.split(' '),
            consumed: 0,
        }
    }

    pub(crate) fn word(&mut self) -> Option<&'a str> {
        if self.consumed > self.data.len() {
            return None;
        }
        let w = self.fields.next()?;
        self.consumed += w.len() + 1;
        Some(w)
    }

    pub(crate) fn real(&mut self) -> Option<f32> {
        let w = self.word()?;
        // Only plain decimals: "inf", "NaN" and exponents are not the thesis's format.
        if !w
            .bytes()
            .all(|b| b.is_ascii_digit() || b == b'.' || b == b'-')
        {
            return None;
        }
        w.parse::<f32>().ok().filter(|v| v.is_finite())
    }

    pub(crate) fn int<T: TryFrom<u64>>(&mut self) -> Option<T> {
        let w = self.word()?;
        if w.is_empty() || !w.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        T::try_from(w.parse::<u64>().ok()?).ok()
    }

    pub(crate) fn flag(&mut self) -> Option<bool> {
        match self.word()? {
            "1" => Some(true),
            "0" => Some(false),
            _ => None,
        }
    }

    pub(crate) fn name(&mut self) -> Option<Name> {
        let w = self.word()?;
        if w.is_empty() {
            return None;
        }
        crate::message::name(w)
    }

    /// Everything after the fields read so far ("" when nothing is left).
    pub(crate) fn tail(&mut self) -> &'a str {
        let rest = self
            .data
            .get(self.consumed.min(self.data.len())..)
            .unwrap_or("");
        self.consumed = self.data.len() + 1;
        rest
    }

    /// True when every field has been read.
    pub(crate) fn done(&self) -> bool {
        self.data.is_empty() || self.consumed > self.data.len()
    }
}

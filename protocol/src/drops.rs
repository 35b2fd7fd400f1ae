//! Why a frame was dropped, and the counters every decoder keeps.
//!
//! Decoders never fail on bad input: they drop the frame, count it by reason and go
//! on with the next one. The counters let an operator see a noisy radio or a wrong
//! key at a glance.

use core::fmt;

/// Why a received frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DropReason {
    /// The bytes between two delimiters are not valid COBS.
    Cobs,
    /// The frame's CRC does not match its contents.
    Crc,
    /// The frame is longer than the link allows.
    TooLong,
    /// The contents do not decode as a message of this direction.
    Undecodable,
    /// The frame names a protocol version this build does not speak.
    UnknownVersion,
    /// A signed frame whose tag does not verify with the link's key in a session
    /// the link knows: forged, or recorded in another session.
    BadSignature,
    /// A signed frame whose counter is not newer than the last one accepted in its
    /// session.
    Replay,
    /// An unsigned frame on a link that requires signatures.
    Unsigned,
    /// A text-framing header that is not `%06d %02d\n`.
    BadHeader,
}

impl DropReason {
    /// Every reason, in the order the counters print.
    pub const ALL: [DropReason; 9] = [
        Self::Cobs,
        Self::Crc,
        Self::TooLong,
        Self::Undecodable,
        Self::UnknownVersion,
        Self::BadSignature,
        Self::Replay,
        Self::Unsigned,
        Self::BadHeader,
    ];

    /// A short lowercase label for logs and counters.
    pub const fn label(self) -> &'static str {
        match self {
            Self::Cobs => "cobs",
            Self::Crc => "crc",
            Self::TooLong => "too long",
            Self::Undecodable => "undecodable",
            Self::UnknownVersion => "unknown version",
            Self::BadSignature => "bad signature",
            Self::Replay => "replay",
            Self::Unsigned => "unsigned",
            Self::BadHeader => "bad header",
        }
    }
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

impl core::error::Error for DropReason {}

/// Dropped-frame counters, one per [`DropReason`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropStats {
    counts: [u64; DropReason::ALL.len()],
}

impl DropStats {
    /// Counts one dropped frame.
    pub fn record(&mut self, reason: DropReason) {
        let slot = &mut self.counts[Self::index(reason)];
        *slot = slot.saturating_add(1);
    }

    /// How many frames were dropped for `reason`.
    pub fn count(&self, reason: DropReason) -> u64 {
        self.counts[Self::index(reason)]
    }

    /// How many frames were dropped for any reason.
    pub fn total(&self) -> u64 {
        self.counts.iter().fold(0u64, |a, b| a.saturating_add(*b))
    }

    fn index(reason: DropReason) -> usize {
        // Fieldless enum declared in the same order as `ALL`.
        reason as usize
    }
}

impl fmt::Display for DropStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for reason in DropReason::ALL {
            let n = self.count(reason);
            if n > 0 {
                if !first {
                    f.write_str(", ")?;
                }
                write!(f, "{}: {}", reason.label(), n)?;
                first = false;
            }
        }
        if first {
            f.write_str("no drops")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_each_reason_separately() {
        let mut stats = DropStats::default();
        stats.record(DropReason::Crc);
        stats.record(DropReason::Crc);
        stats.record(DropReason::Replay);
        assert_eq!(stats.count(DropReason::Crc), 2);
        assert_eq!(stats.count(DropReason::Replay), 1);
        assert_eq!(stats.count(DropReason::Cobs), 0);
        assert_eq!(stats.total(), 3);
    }
}

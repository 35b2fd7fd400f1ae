//! Frame authentication, modelled on MAVLink 2 signing (`spec/protocol.md`, "Link
//! safety").
//!
//! A signed frame carries a 64-bit timestamp and a truncated HMAC-SHA256 tag over the
//! envelope bytes and the timestamp. The receiver accepts a frame only when the tag
//! verifies and the timestamp is strictly newer than the last one it accepted from that
//! sender, so a recorded frame cannot be replayed. Keys are plain bytes from the caller:
//! where they are stored (an owner-only file) is the application's business.

use core::fmt;

use heapless::LinearMap;
use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::drops::DropReason;
use crate::message::Name;

/// Tag bytes kept from the HMAC-SHA256 output (128 bits).
pub const TAG_LEN: usize = 16;
/// Timestamp bytes on the wire (little-endian u64).
pub const TIMESTAMP_LEN: usize = 8;
/// Bytes a signature adds to a frame.
pub const SIGNATURE_LEN: usize = TIMESTAMP_LEN + TAG_LEN;
/// Senders whose last timestamp one verifier remembers.
pub const MAX_SENDERS: usize = 16;

type HmacSha256 = Hmac<Sha256>;

/// A shared secret key. Its `Debug` never shows the bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl Key {
    /// Wraps 32 secret bytes.
    pub const fn new(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    fn mac(&self) -> HmacSha256 {
        // HMAC takes keys of any length, so this cannot fail; the fallback only keeps
        // the type total.
        <HmacSha256 as Mac>::new_from_slice(&self.0)
            .unwrap_or_else(|_| unreachable!("hmac accepts 32-byte keys"))
    }
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Key(..)")
    }
}

/// The signature block a signed frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signature {
    /// Strictly increasing per sender, microseconds on the sender's clock.
    pub timestamp: u64,
    /// Truncated HMAC-SHA256 over the envelope bytes then the timestamp.
    pub tag: [u8; TAG_LEN],
}

impl Signature {
    /// The wire form: timestamp little-endian, then the tag.
    pub fn to_bytes(&self) -> [u8; SIGNATURE_LEN] {
        let mut out = [0u8; SIGNATURE_LEN];
        out[..TIMESTAMP_LEN].copy_from_slice(&self.timestamp.to_le_bytes());
        out[TIMESTAMP_LEN..].copy_from_slice(&self.tag);
        out
    }

    /// Reads the wire form; `None` unless `bytes` is exactly [`SIGNATURE_LEN`] long.
    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != SIGNATURE_LEN {
            return None;
        }
        let mut ts = [0u8; TIMESTAMP_LEN];
        ts.copy_from_slice(&bytes[..TIMESTAMP_LEN]);
        let mut tag = [0u8; TAG_LEN];
        tag.copy_from_slice(&bytes[TIMESTAMP_LEN..]);
        Some(Self {
            timestamp: u64::from_le_bytes(ts),
            tag,
        })
    }
}

fn keyed_mac(key: &Key, signed: &[u8], timestamp: u64) -> HmacSha256 {
    let mut mac = key.mac();
    mac.update(signed);
    mac.update(&timestamp.to_le_bytes());
    mac
}

/// Signs outgoing frames with strictly increasing timestamps.
#[derive(Debug, Clone)]
pub struct Signer {
    key: Key,
    last: u64,
}

impl Signer {
    /// A signer that has not signed anything yet.
    pub fn new(key: Key) -> Self {
        Self { key, last: 0 }
    }

    /// Signs `signed` (the envelope bytes). The timestamp is `now_us`, or one more than
    /// the previous one when the clock has not moved on, so it always increases.
    pub fn sign(&mut self, signed: &[u8], now_us: u64) -> Signature {
        let timestamp = now_us.max(self.last.saturating_add(1));
        self.last = timestamp;
        let full = keyed_mac(&self.key, signed, timestamp)
            .finalize()
            .into_bytes();
        let mut tag = [0u8; TAG_LEN];
        tag.copy_from_slice(&full[..TAG_LEN]);
        Signature { timestamp, tag }
    }
}

/// Checks incoming frames: tag, freshness, and whether signing is required.
#[derive(Debug, Clone)]
pub struct Verifier {
    key: Key,
    require: bool,
    last: LinearMap<Name, u64, MAX_SENDERS>,
}

impl Verifier {
    /// A verifier for `key`; with `require`, unsigned frames are refused.
    pub fn new(key: Key, require: bool) -> Self {
        Self {
            key,
            require,
            last: LinearMap::new(),
        }
    }

    /// Whether unsigned frames are refused.
    pub fn requires_signatures(&self) -> bool {
        self.require
    }

    /// Accepts or refuses one frame from `sender` whose envelope bytes are `signed`.
    /// The replay window only moves on for frames whose tag verified, so forged
    /// frames cannot push it forward.
    pub fn verify(
        &mut self,
        sender: &Name,
        signed: &[u8],
        signature: Option<&Signature>,
    ) -> Result<(), DropReason> {
        let Some(sig) = signature else {
            return if self.require {
                Err(DropReason::Unsigned)
            } else {
                Ok(())
            };
        };
        keyed_mac(&self.key, signed, sig.timestamp)
            .verify_truncated_left(&sig.tag)
            .map_err(|_| DropReason::BadSignature)?;
        match self.last.get_mut(sender) {
            Some(last) if sig.timestamp <= *last => return Err(DropReason::Replay),
            Some(last) => *last = sig.timestamp,
            None => {
                // A full table means more senders than one link should ever carry;
                // refusing is safer than forgetting a sender's replay window.
                self.last
                    .insert(sender.clone(), sig.timestamp)
                    .map_err(|_| DropReason::BadSignature)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::name;

    fn key(b: u8) -> Key {
        Key::new([b; 32])
    }

    #[test]
    fn signer_timestamps_increase_even_when_the_clock_stands_still() {
        let mut signer = Signer::new(key(1));
        let a = signer.sign(b"x", 100);
        let b = signer.sign(b"x", 100);
        let c = signer.sign(b"x", 50);
        assert_eq!((a.timestamp, b.timestamp, c.timestamp), (100, 101, 102));
    }

    #[test]
    fn verifier_accepts_fresh_frames_and_refuses_replays() {
        let mut signer = Signer::new(key(1));
        let mut verifier = Verifier::new(key(1), true);
        let who = name("rover1").unwrap();
        let first = signer.sign(b"frame", 10);
        let second = signer.sign(b"frame", 20);
        assert_eq!(verifier.verify(&who, b"frame", Some(&first)), Ok(()));
        assert_eq!(verifier.verify(&who, b"frame", Some(&second)), Ok(()));
        assert_eq!(
            verifier.verify(&who, b"frame", Some(&first)),
            Err(DropReason::Replay)
        );
    }

    #[test]
    fn verifier_refuses_a_wrong_key_a_changed_body_and_missing_signatures() {
        let mut signer = Signer::new(key(1));
        let mut verifier = Verifier::new(key(2), true);
        let who = name("rover1").unwrap();
        let sig = signer.sign(b"frame", 10);
        assert_eq!(
            verifier.verify(&who, b"frame", Some(&sig)),
            Err(DropReason::BadSignature)
        );
        let mut right = Verifier::new(key(1), true);
        assert_eq!(
            right.verify(&who, b"framf", Some(&sig)),
            Err(DropReason::BadSignature)
        );
        assert_eq!(
            right.verify(&who, b"frame", None),
            Err(DropReason::Unsigned)
        );
        let mut optional = Verifier::new(key(1), false);
        assert_eq!(optional.verify(&who, b"frame", None), Ok(()));
    }

    #[test]
    fn a_forged_frame_does_not_move_the_replay_window() {
        let mut signer = Signer::new(key(1));
        let mut verifier = Verifier::new(key(1), true);
        let who = name("rover1").unwrap();
        let good = signer.sign(b"frame", 10);
        let forged = Signature {
            timestamp: u64::MAX,
            tag: [0; TAG_LEN],
        };
        assert_eq!(
            verifier.verify(&who, b"frame", Some(&forged)),
            Err(DropReason::BadSignature)
        );
        assert_eq!(verifier.verify(&who, b"frame", Some(&good)), Ok(()));
    }
}

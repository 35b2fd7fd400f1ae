//! Frame authentication, modelled on MAVLink 2 signing and bound to the link's session
//! (`spec/protocol.md`, "Link safety" and "Sessions").
//!
//! A signed frame carries a 64-bit counter and a truncated HMAC-SHA256 tag over
//! `na || nb || counter || envelope`, where `(na, nb)` are the session's nonces
//! ([`crate::session`]). The tag proves the key; the nonces tie the frame to one
//! session; the counter, which must grow within that session, stops a replay inside
//! it. Keys are plain bytes from the caller: where they are stored (an owner-only
//! file) is the application's business.

use core::fmt;

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::drops::DropReason;
use crate::session::SessionId;

/// Tag bytes kept from the HMAC-SHA256 output (128 bits).
pub const TAG_LEN: usize = 16;
/// Counter bytes on the wire (little-endian u64).
pub const COUNTER_LEN: usize = 8;
/// Bytes a signature adds to a frame.
pub const SIGNATURE_LEN: usize = COUNTER_LEN + TAG_LEN;

type HmacSha256 = Hmac<Sha256>;

/// A shared secret key. Its `Debug` never shows the bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl Key {
    /// Wraps 32 secret bytes.
    pub const fn new(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    fn mac(&self, session: &SessionId, counter: u64, signed: &[u8]) -> HmacSha256 {
        // HMAC takes keys of any length, so this cannot fail; the fallback only keeps
        // the type total.
        let mut mac = <HmacSha256 as Mac>::new_from_slice(&self.0)
            .unwrap_or_else(|_| unreachable!("hmac accepts 32-byte keys"));
        mac.update(&session.agent);
        mac.update(&session.executive);
        mac.update(&counter.to_le_bytes());
        mac.update(signed);
        mac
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
    /// The sender's frame counter in the session: 1 for its first frame, then +1.
    pub counter: u64,
    /// Truncated HMAC-SHA256 over the nonces, the counter and the envelope bytes.
    pub tag: [u8; TAG_LEN],
}

impl Signature {
    /// The wire form: counter little-endian, then the tag.
    pub fn to_bytes(&self) -> [u8; SIGNATURE_LEN] {
        let mut out = [0u8; SIGNATURE_LEN];
        out[..COUNTER_LEN].copy_from_slice(&self.counter.to_le_bytes());
        out[COUNTER_LEN..].copy_from_slice(&self.tag);
        out
    }

    /// Reads the wire form; `None` unless `bytes` is exactly [`SIGNATURE_LEN`] long.
    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != SIGNATURE_LEN {
            return None;
        }
        let mut counter = [0u8; COUNTER_LEN];
        counter.copy_from_slice(&bytes[..COUNTER_LEN]);
        let mut tag = [0u8; TAG_LEN];
        tag.copy_from_slice(&bytes[COUNTER_LEN..]);
        Some(Self {
            counter: u64::from_le_bytes(counter),
            tag,
        })
    }
}

/// Signs outgoing frames with the link's key.
#[derive(Debug, Clone)]
pub struct Signer {
    key: Key,
}

impl Signer {
    /// A signer for `key`.
    pub fn new(key: Key) -> Self {
        Self { key }
    }

    /// Signs the envelope bytes `signed` as frame `counter` of `session`.
    pub fn sign(&self, session: &SessionId, counter: u64, signed: &[u8]) -> Signature {
        let full = self
            .key
            .mac(session, counter, signed)
            .finalize()
            .into_bytes();
        let mut tag = [0u8; TAG_LEN];
        tag.copy_from_slice(&full[..TAG_LEN]);
        Signature { counter, tag }
    }
}

/// Checks incoming frames' tags, and says whether unsigned frames are refused.
/// Freshness (the counter) is the session's business: see [`crate::session::Session`].
#[derive(Debug, Clone)]
pub struct Verifier {
    key: Key,
    require: bool,
}

impl Verifier {
    /// A verifier for `key`; with `require`, unsigned frames are refused.
    pub fn new(key: Key, require: bool) -> Self {
        Self { key, require }
    }

    /// Whether unsigned frames are refused.
    pub fn requires_signatures(&self) -> bool {
        self.require
    }

    /// Whether `signature` is the tag of the envelope bytes `signed` in `session`.
    pub fn check(
        &self,
        session: &SessionId,
        signed: &[u8],
        signature: &Signature,
    ) -> Result<(), DropReason> {
        self.key
            .mac(session, signature.counter, signed)
            .verify_truncated_left(&signature.tag)
            .map_err(|_| DropReason::BadSignature)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::NONCE_LEN;

    fn key(b: u8) -> Key {
        Key::new([b; 32])
    }

    fn session(a: u8, b: u8) -> SessionId {
        SessionId {
            agent: [a; NONCE_LEN],
            executive: [b; NONCE_LEN],
        }
    }

    #[test]
    fn a_tag_verifies_with_its_key_body_counter_and_session_only() {
        let signer = Signer::new(key(1));
        let sig = signer.sign(&session(1, 2), 7, b"frame");
        let right = Verifier::new(key(1), true);
        assert_eq!(right.check(&session(1, 2), b"frame", &sig), Ok(()));
        let bad = Err(DropReason::BadSignature);
        assert_eq!(
            Verifier::new(key(2), true).check(&session(1, 2), b"frame", &sig),
            bad
        );
        assert_eq!(right.check(&session(1, 2), b"framf", &sig), bad);
        assert_eq!(right.check(&session(1, 3), b"frame", &sig), bad);
        assert_eq!(right.check(&session(4, 2), b"frame", &sig), bad);
        let moved = Signature { counter: 8, ..sig };
        assert_eq!(right.check(&session(1, 2), b"frame", &moved), bad);
    }

    #[test]
    fn a_signature_reads_back_from_its_wire_form() {
        let sig = Signer::new(key(1)).sign(&session(0, 0), 0x0102, b"x");
        let bytes = sig.to_bytes();
        assert_eq!(&bytes[..COUNTER_LEN], &[2, 1, 0, 0, 0, 0, 0, 0]);
        assert_eq!(Signature::from_bytes(&bytes), Some(sig));
        assert_eq!(Signature::from_bytes(&bytes[1..]), None);
    }
}

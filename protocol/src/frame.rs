//! The framed binary codec (`spec/protocol.md`, "Framing", 1).
//!
//! On the wire a frame is `COBS(body) 0x00` with
//! `body = postcard(Envelope) [timestamp tag] crc32`:
//! - the envelope's first field is the protocol version, a single byte, so a frame of
//!   an unknown version is recognised before its message is decoded;
//! - the optional signature block ([`crate::signing`]) follows the envelope;
//! - the CRC (CRC-32/ISO-HDLC, little-endian) covers everything before it.
//!
//! [`FrameDecoder`] is the streaming side: it takes bytes in any chunking, yields whole
//! envelopes, and drops and counts everything else, resynchronising at the next 0x00.

use core::marker::PhantomData;

use crc::{CRC_32_ISO_HDLC, Crc};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::drops::{DropReason, DropStats};
use crate::message::{FiniteValues, Name};
use crate::signing::{SIGNATURE_LEN, Signature, Signer, Verifier};

/// The protocol version this build speaks; a change of wire bytes bumps it.
pub const PROTOCOL_VERSION: u8 = 1;
/// Longest serialised envelope.
pub const MAX_ENVELOPE: usize = 512;
/// CRC bytes at the end of every body.
pub const CRC_LEN: usize = 4;
/// Longest body: envelope, signature and CRC.
pub const MAX_BODY: usize = MAX_ENVELOPE + SIGNATURE_LEN + CRC_LEN;
/// Longest frame on the wire, COBS overhead and the 0x00 delimiter included.
pub const MAX_FRAME: usize = cobs::max_encoding_length(MAX_BODY) + 1;
/// The frame delimiter.
pub const DELIMITER: u8 = 0x00;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Who sent a message, in which order, in which protocol version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope<M> {
    /// Protocol version; always first on the wire.
    pub version: u8,
    /// Sender's id as the mission names it (`"basestation"` for the executive).
    pub sender: Name,
    /// Per-sender sequence number, +1 per frame, wrapping.
    pub seq: u32,
    /// The message.
    pub message: M,
}

impl<M> Envelope<M> {
    /// An envelope of the current protocol version.
    pub fn new(sender: Name, seq: u32, message: M) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            sender,
            seq,
            message,
        }
    }
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// The message does not fit the frame limit.
    TooLong,
    /// The output buffer is smaller than the encoded frame.
    BufferTooSmall,
    /// A real is NaN or infinite (text framing only).
    NonFinite,
    /// A name is empty, holds a space, or is a reserved word (text framing only).
    BadField,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::TooLong => "message too long for one frame",
            Self::BufferTooSmall => "output buffer too small for the frame",
            Self::NonFinite => "a real field is not finite",
            Self::BadField => "a name field is empty, holds a space or is reserved",
        })
    }
}

impl core::error::Error for EncodeError {}

/// Encodes one envelope into `out` as a complete frame (delimiter included), signing
/// it when a signer is given. Returns the number of bytes written.
pub fn encode<M: Serialize>(
    envelope: &Envelope<M>,
    signer: Option<(&mut Signer, u64)>,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut body = [0u8; MAX_BODY];
    let mut len = postcard::to_slice(envelope, &mut body[..MAX_ENVELOPE])
        .map_err(|_| EncodeError::TooLong)?
        .len();
    if let Some((signer, now_us)) = signer {
        let sig = signer.sign(&body[..len], now_us).to_bytes();
        body[len..len + SIGNATURE_LEN].copy_from_slice(&sig);
        len += SIGNATURE_LEN;
    }
    seal(&mut body, len, out)
}

/// Frames a raw body: appends the CRC to `buf[..len]` and writes the COBS-encoded
/// frame with its delimiter to `out`. `buf` needs [`CRC_LEN`] bytes of room after the
/// body. Encoders use it after serialising; fuzzers use it to reach past the CRC.
///
/// Fails with [`EncodeError::TooLong`] when `len` plus the CRC does not fit `buf`, and
/// with [`EncodeError::BufferTooSmall`] when the frame does not fit `out`.
pub fn seal(buf: &mut [u8], len: usize, out: &mut [u8]) -> Result<usize, EncodeError> {
    let sealed_len = len.checked_add(CRC_LEN).ok_or(EncodeError::TooLong)?;
    let sealed = buf.get_mut(..sealed_len).ok_or(EncodeError::TooLong)?;
    let (body, crc) = sealed.split_at_mut(len);
    crc.copy_from_slice(&CRC32.checksum(body).to_le_bytes());
    let n = cobs::try_encode(sealed, out).map_err(|_| EncodeError::BufferTooSmall)?;
    let end = out.get_mut(n).ok_or(EncodeError::BufferTooSmall)?;
    *end = DELIMITER;
    Ok(n + 1)
}

/// Decodes the bytes of one frame between delimiters (COBS-encoded, delimiter
/// excluded), in place. A verifier, when given, decides on the signature.
pub fn decode<M: DeserializeOwned + FiniteValues>(
    encoded: &mut [u8],
    verifier: Option<&mut Verifier>,
) -> Result<Envelope<M>, DropReason> {
    if encoded.len() > MAX_FRAME - 1 {
        return Err(DropReason::TooLong);
    }
    let n = cobs::decode_in_place(encoded).map_err(|_| DropReason::Cobs)?;
    let raw = &encoded[..n];
    if raw.len() <= CRC_LEN {
        return Err(DropReason::Crc);
    }
    let (body, crc) = raw.split_at(raw.len() - CRC_LEN);
    if CRC32.checksum(body).to_le_bytes() != crc {
        return Err(DropReason::Crc);
    }
    if body[0] != PROTOCOL_VERSION {
        return Err(DropReason::UnknownVersion);
    }
    let (envelope, rest): (Envelope<M>, &[u8]) =
        postcard::take_from_bytes(body).map_err(|_| DropReason::Undecodable)?;
    let signed = &body[..body.len() - rest.len()];
    let signature = match rest.len() {
        0 => None,
        SIGNATURE_LEN => Signature::from_bytes(rest),
        _ => return Err(DropReason::Undecodable),
    };
    if let Some(verifier) = verifier {
        verifier.verify(&envelope.sender, signed, signature.as_ref())?;
    }
    if !envelope.message.is_finite() {
        return Err(DropReason::Undecodable);
    }
    Ok(envelope)
}

/// Streaming decoder for one direction of a link.
#[derive(Debug)]
pub struct FrameDecoder<M> {
    buf: heapless::Vec<u8, MAX_FRAME>,
    overflowed: bool,
    stats: DropStats,
    verifier: Option<Verifier>,
    _message: PhantomData<fn() -> M>,
}

impl<M: DeserializeOwned + FiniteValues> Default for FrameDecoder<M> {
    fn default() -> Self {
        Self::new(None)
    }
}

impl<M: DeserializeOwned + FiniteValues> FrameDecoder<M> {
    /// A decoder; with a verifier it checks signatures as that verifier says.
    pub fn new(verifier: Option<Verifier>) -> Self {
        Self {
            buf: heapless::Vec::new(),
            overflowed: false,
            stats: DropStats::default(),
            verifier,
            _message: PhantomData,
        }
    }

    /// Takes one byte; returns an envelope when it completed a good frame.
    pub fn push(&mut self, byte: u8) -> Option<Envelope<M>> {
        if byte != DELIMITER {
            if self.buf.push(byte).is_err() {
                self.overflowed = true;
            }
            return None;
        }
        let overflowed = core::mem::replace(&mut self.overflowed, false);
        if overflowed {
            self.stats.record(DropReason::TooLong);
            self.buf.clear();
            return None;
        }
        if self.buf.is_empty() {
            // Back-to-back delimiters are how a sender flushes a line: not a drop.
            return None;
        }
        let result = decode(&mut self.buf, self.verifier.as_mut());
        self.buf.clear();
        match result {
            Ok(envelope) => Some(envelope),
            Err(reason) => {
                self.stats.record(reason);
                None
            }
        }
    }

    /// Takes a chunk of bytes and hands every good envelope in it to `on_message`.
    pub fn feed(&mut self, bytes: &[u8], mut on_message: impl FnMut(Envelope<M>)) {
        for &b in bytes {
            if let Some(envelope) = self.push(b) {
                on_message(envelope);
            }
        }
    }

    /// The drop counters so far.
    pub fn stats(&self) -> DropStats {
        self.stats
    }

    /// Bytes of an unfinished frame held right now.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }
}

//! The framed binary codec (`spec/protocol.md`, "Framing", 1).
//!
//! On the wire a frame is `COBS(body) 0x00` with
//! `body = postcard(Envelope) [counter tag] crc32`:
//! - the envelope's first field is the protocol version, a single byte, so a frame of
//!   an unknown version is recognised before its message is decoded;
//! - the optional signature block ([`crate::signing`]: counter and tag) follows the
//!   envelope;
//! - the CRC (CRC-32/ISO-HDLC, little-endian) covers everything before it.
//!
//! [`FrameDecoder`] is the streaming side: it takes bytes in any chunking, yields whole
//! frames, and drops and counts everything else, resynchronising at the next 0x00.
//! Whether a signed frame is accepted depends on the link's session, so the decoder
//! hands each frame to a check the caller gives ([`FrameDecoder::push_with`]); the
//! link core ([`crate::link::LinkCore`]) is that caller.

use core::marker::PhantomData;

use crc::{CRC_32_ISO_HDLC, Crc};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::drops::{DropReason, DropStats};
use crate::message::{FiniteValues, Name};
use crate::session::SessionId;
use crate::signing::{SIGNATURE_LEN, Signature, Signer};

/// The protocol version this build speaks; a change of wire bytes bumps it. Version 2
/// binds signatures to sessions (a nonce in `Hello`, the `Welcome` answer, counters
/// instead of timestamps).
pub const PROTOCOL_VERSION: u8 = 2;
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
    /// The message exists only in the binary framing: sessions need signatures.
    BinaryOnly,
    /// A signed link has no open session to sign in yet.
    NoSession,
    /// `Hello` and `Welcome` open a session on a signed link: they are sent with the
    /// link's `hello` and `welcome`, which give them their nonces.
    Handshake,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::TooLong => "message too long for one frame",
            Self::BufferTooSmall => "output buffer too small for the frame",
            Self::NonFinite => "a real field is not finite",
            Self::BadField => "a name field is empty, holds a space or is reserved",
            Self::BinaryOnly => "the message exists only in the binary framing",
            Self::NoSession => {
                "no session on this signed link yet - the agent says Hello and the executive answers Welcome first"
            }
            Self::Handshake => "Hello and Welcome are sent with the link's hello and welcome",
        })
    }
}

impl core::error::Error for EncodeError {}

/// How one frame is signed: by whom, in which session, as which frame of it.
#[derive(Debug, Clone, Copy)]
pub struct Signing<'a> {
    /// The link's signer.
    pub signer: &'a Signer,
    /// The session the frame belongs to.
    pub session: SessionId,
    /// The sender's counter for this frame in that session.
    pub counter: u64,
}

/// Encodes one envelope into `out` as a complete frame (delimiter included), signed
/// when `signing` is given. Returns the number of bytes written.
pub fn encode<M: Serialize>(
    envelope: &Envelope<M>,
    signing: Option<Signing<'_>>,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let mut body = [0u8; MAX_BODY];
    let mut len = postcard::to_slice(envelope, &mut body[..MAX_ENVELOPE])
        .map_err(|_| EncodeError::TooLong)?
        .len();
    if let Some(s) = signing {
        let sig = s
            .signer
            .sign(&s.session, s.counter, &body[..len])
            .to_bytes();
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

/// One frame as it came off the wire, before the link's session has judged it.
#[derive(Debug)]
pub struct Decoded<'a, M> {
    /// The envelope.
    pub envelope: Envelope<M>,
    /// The serialised envelope: what the signature covers.
    pub signed: &'a [u8],
    /// The signature block, when the frame has one.
    pub signature: Option<Signature>,
}

/// Decodes the bytes of one frame between delimiters (COBS-encoded, delimiter
/// excluded), in place. The signature, if any, is returned unchecked.
pub fn decode<M: DeserializeOwned + FiniteValues>(
    encoded: &mut [u8],
) -> Result<Decoded<'_, M>, DropReason> {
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
    if !envelope.message.is_finite() {
        return Err(DropReason::Undecodable);
    }
    Ok(Decoded {
        envelope,
        signed,
        signature,
    })
}

/// Streaming decoder for one direction of a link.
#[derive(Debug)]
pub struct FrameDecoder<M> {
    buf: heapless::Vec<u8, MAX_FRAME>,
    overflowed: bool,
    stats: DropStats,
    _message: PhantomData<fn() -> M>,
}

impl<M: DeserializeOwned + FiniteValues> Default for FrameDecoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: DeserializeOwned + FiniteValues> FrameDecoder<M> {
    /// A decoder waiting for the first frame.
    pub fn new() -> Self {
        Self {
            buf: heapless::Vec::new(),
            overflowed: false,
            stats: DropStats::default(),
            _message: PhantomData,
        }
    }

    /// Takes one byte; when it ends a frame that decodes, hands the frame to `check`,
    /// whose answer is returned. Every frame refused, by the framing or by `check`, is
    /// counted in [`FrameDecoder::stats`].
    pub fn push_with<R>(
        &mut self,
        byte: u8,
        check: impl FnOnce(Decoded<'_, M>) -> Result<R, DropReason>,
    ) -> Option<R> {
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
        let result = decode(&mut self.buf).and_then(check);
        self.buf.clear();
        match result {
            Ok(r) => Some(r),
            Err(reason) => {
                self.stats.record(reason);
                None
            }
        }
    }

    /// Takes one byte; returns an envelope when it completed a frame that decodes,
    /// signed or not (signatures are not checked here).
    pub fn push(&mut self, byte: u8) -> Option<Envelope<M>> {
        self.push_with(byte, |d| Ok(d.envelope))
    }

    /// Takes a chunk of bytes and hands every envelope in it to `on_message`.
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

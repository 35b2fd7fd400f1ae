//! One end of an agent link: a framing over a [`Transport`].
//!
//! The same type serves the executive (sending [`ToAgent`](crate::ToAgent), receiving
//! [`ToExecutive`](crate::ToExecutive)) and the agents (the other way round), in
//! either framing, so a whole exchange runs in a unit test over the in-memory pair.

use serde::{Serialize, de::DeserializeOwned};

use crate::drops::DropStats;
use crate::frame::{self, EncodeError, Envelope, FrameDecoder, MAX_FRAME};
use crate::message::{FiniteValues, Name};
use crate::signing::{Signer, Verifier};
use crate::text::{self, MAX_TEXT_FRAME, TextDecoder, TextMessage};
use crate::transport::Transport;

/// Bytes read from the transport per call.
const READ_CHUNK: usize = 64;
const OUT_BUF: usize = if MAX_FRAME > MAX_TEXT_FRAME {
    MAX_FRAME
} else {
    MAX_TEXT_FRAME
};
/// Most received bytes one [`Link::poll`] call decodes: the longest frame of either
/// framing twice over, so a whole frame behind a frame's worth of garbage still comes
/// out of one call, while a 57600-baud radio (about 6 kB/s) needs only a few calls a
/// second to keep up.
pub const POLL_BUDGET: usize = 2 * OUT_BUF;

/// Which framing a link speaks (chosen per agent in the mission configuration).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Framing {
    /// postcard + CRC + COBS frames (the default).
    Binary,
    /// The thesis's `%06d %02d\n` text framing.
    Text,
}

/// A message as it arrived.
#[derive(Debug, Clone, PartialEq)]
pub struct Received<M> {
    /// The sender's id and sequence number (binary framing only).
    pub origin: Option<(Name, u32)>,
    /// The message.
    pub message: M,
}

/// Why a link operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum LinkError<E> {
    /// The transport failed.
    Transport(E),
    /// The message could not be encoded.
    Encode(EncodeError),
    /// The transport's `recv` reported more bytes than the buffer it was handed: a bug
    /// in the transport, whose bytes cannot be trusted.
    RecvOverrun {
        /// Bytes the transport said it wrote.
        reported: usize,
        /// Size of the buffer it was given.
        capacity: usize,
    },
}

impl<E: core::fmt::Display> core::fmt::Display for LinkError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Transport(e) => write!(f, "link transport failed: {e}"),
            Self::Encode(e) => write!(f, "cannot encode message: {e}"),
            Self::RecvOverrun { reported, capacity } => write!(
                f,
                "link transport reported {reported} bytes received into a {capacity}-byte \
                 buffer - its recv implementation is broken"
            ),
        }
    }
}

impl<E: core::fmt::Debug + core::fmt::Display> core::error::Error for LinkError<E> {}

enum Decoder<In> {
    Binary(FrameDecoder<In>),
    Text(TextDecoder<In>),
}

/// One end of a link: sends `Out`, receives `In`.
pub struct Link<T, Out, In> {
    transport: T,
    id: Name,
    seq: u32,
    signer: Option<Signer>,
    decoder: Decoder<In>,
    inbox: [u8; READ_CHUNK],
    inbox_pos: usize,
    inbox_len: usize,
    _out: core::marker::PhantomData<fn(Out)>,
}

impl<T, Out, In> Link<T, Out, In>
where
    T: Transport,
    Out: Serialize + TextMessage,
    In: DeserializeOwned + TextMessage + FiniteValues,
{
    /// A binary-framed link speaking as `id`, signing with `signer` when given and
    /// checking received frames with `verifier` when given.
    pub fn binary(
        transport: T,
        id: Name,
        signer: Option<Signer>,
        verifier: Option<Verifier>,
    ) -> Self {
        Self::with_decoder(
            transport,
            id,
            signer,
            Decoder::Binary(FrameDecoder::new(verifier)),
        )
    }

    /// A text-framed (legacy) link; it carries no sender id or signature.
    pub fn text(transport: T, id: Name) -> Self {
        Self::with_decoder(transport, id, None, Decoder::Text(TextDecoder::new()))
    }

    fn with_decoder(transport: T, id: Name, signer: Option<Signer>, decoder: Decoder<In>) -> Self {
        Self {
            transport,
            id,
            seq: 0,
            signer,
            decoder,
            inbox: [0; READ_CHUNK],
            inbox_pos: 0,
            inbox_len: 0,
            _out: core::marker::PhantomData,
        }
    }

    /// The framing this link speaks.
    pub fn framing(&self) -> Framing {
        match self.decoder {
            Decoder::Binary(_) => Framing::Binary,
            Decoder::Text(_) => Framing::Text,
        }
    }

    /// Encodes and sends one message; `now_us` stamps the signature, if any.
    pub fn send(&mut self, message: &Out, now_us: u64) -> Result<(), LinkError<T::Error>> {
        let mut out = [0u8; OUT_BUF];
        let n = match self.decoder {
            Decoder::Binary(_) => {
                let envelope = Envelope::new(self.id.clone(), self.seq, message);
                let signer = self.signer.as_mut().map(|s| (s, now_us));
                frame::encode(&envelope, signer, &mut out)
            }
            Decoder::Text(_) => text::encode(message, &mut out),
        }
        .map_err(LinkError::Encode)?;
        self.transport
            .send_frame(&out[..n])
            .map_err(LinkError::Transport)?;
        self.seq = self.seq.wrapping_add(1);
        Ok(())
    }

    /// Returns the next message that has arrived whole, or `None` when there is none
    /// yet. Bad frames are dropped and counted in [`Link::stats`].
    ///
    /// One call decodes at most [`POLL_BUDGET`] received bytes, so a peer that streams
    /// without pause (or sends nothing but garbage) cannot keep the caller inside
    /// `poll`: `None` then means "nothing whole yet", and the rest is decoded by the
    /// next calls. A transport that reports more bytes than the buffer it was given is
    /// broken; that is [`LinkError::RecvOverrun`], and those bytes are discarded.
    pub fn poll(&mut self) -> Result<Option<Received<In>>, LinkError<T::Error>> {
        let mut budget = POLL_BUDGET;
        while budget > 0 {
            if self.inbox_pos == self.inbox_len && !self.refill()? {
                return Ok(None);
            }
            let end = self.inbox_len.min(self.inbox_pos + budget);
            while self.inbox_pos < end {
                let byte = self.inbox[self.inbox_pos];
                self.inbox_pos += 1;
                budget -= 1;
                if let Some(received) = self.decode(byte) {
                    return Ok(Some(received));
                }
            }
        }
        Ok(None)
    }

    /// Reads the next bytes from the transport into the inbox; false when none came.
    fn refill(&mut self) -> Result<bool, LinkError<T::Error>> {
        self.inbox_pos = 0;
        self.inbox_len = 0;
        let n = self
            .transport
            .recv(&mut self.inbox)
            .map_err(LinkError::Transport)?;
        if n > self.inbox.len() {
            return Err(LinkError::RecvOverrun {
                reported: n,
                capacity: self.inbox.len(),
            });
        }
        self.inbox_len = n;
        Ok(n > 0)
    }

    /// Feeds one received byte to the framing's decoder.
    fn decode(&mut self, byte: u8) -> Option<Received<In>> {
        match &mut self.decoder {
            Decoder::Binary(d) => d.push(byte).map(|e| Received {
                origin: Some((e.sender, e.seq)),
                message: e.message,
            }),
            Decoder::Text(d) => d.push(byte).map(|message| Received {
                origin: None,
                message,
            }),
        }
    }

    /// Drop counters of the receiving side.
    pub fn stats(&self) -> DropStats {
        match &self.decoder {
            Decoder::Binary(d) => d.stats(),
            Decoder::Text(d) => d.stats(),
        }
    }

    /// Gives the transport back.
    pub fn release(self) -> T {
        self.transport
    }
}

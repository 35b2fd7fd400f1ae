//! The blocking end of a link: a [`LinkCore`] over a [`Transport`] (the rover's side;
//! the base station has an async loop around the same core).

use super::{Framing, LinkCore, LinkFault, MAX_ENCODED, Receivable, Received, Sendable};
use crate::drops::DropStats;
use crate::frame::EncodeError;
use crate::message::{Hello, Name, ToAgent, ToExecutive};
use crate::session::Nonce;
use crate::signing::{Signer, Verifier};
use crate::transport::Transport;

/// Bytes read from the transport per call.
const READ_CHUNK: usize = 64;
/// Most received bytes one [`Link::poll`] call decodes: the longest frame of either
/// framing twice over, so a whole frame behind a frame's worth of garbage still comes
/// out of one call, while a 57600-baud radio (about 6 kB/s) needs only a few calls a
/// second to keep up.
pub const POLL_BUDGET: usize = 2 * MAX_ENCODED;

/// Why a link operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum LinkError<E> {
    /// The transport failed.
    Transport(E),
    /// The message could not be encoded.
    Encode(EncodeError),
    /// The peer broke the framing beyond repair (a bad text header).
    Fault(LinkFault),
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
            Self::Fault(e) => write!(f, "{e}"),
            Self::RecvOverrun { reported, capacity } => write!(
                f,
                "link transport reported {reported} bytes received into a {capacity}-byte \
                 buffer - its recv implementation is broken"
            ),
        }
    }
}

impl<E: core::fmt::Debug + core::fmt::Display> core::error::Error for LinkError<E> {}

/// One end of a link over a blocking transport: sends `Out`, receives `In`.
pub struct Link<T, Out, In> {
    transport: T,
    core: LinkCore<Out, In>,
    inbox: [u8; READ_CHUNK],
    inbox_pos: usize,
    inbox_len: usize,
}

impl<T: Transport, Out: Sendable, In: Receivable> Link<T, Out, In> {
    /// A link over `transport` with `core` as its end.
    pub fn new(transport: T, core: LinkCore<Out, In>) -> Self {
        Self {
            transport,
            core,
            inbox: [0; READ_CHUNK],
            inbox_pos: 0,
            inbox_len: 0,
        }
    }

    /// A binary-framed link speaking as `id` (see [`LinkCore::binary`]).
    pub fn binary(
        transport: T,
        id: Name,
        signer: Option<Signer>,
        verifier: Option<Verifier>,
    ) -> Self {
        Self::new(transport, LinkCore::binary(id, signer, verifier))
    }

    /// A text-framed (legacy) link; it carries no sender id or signature.
    pub fn text(transport: T, id: Name) -> Self {
        Self::new(transport, LinkCore::text(id))
    }

    /// The framing this link speaks.
    pub fn framing(&self) -> Framing {
        self.core.framing()
    }

    /// The sans-io end inside, for its session state.
    pub fn core(&self) -> &LinkCore<Out, In> {
        &self.core
    }

    /// Encodes and sends one message (signed in the open session on a signed link).
    pub fn send(&mut self, message: &Out) -> Result<(), LinkError<T::Error>> {
        self.send_with(|core, out| core.encode(message, out))
    }

    /// Sends the frame `encode` writes with the core.
    fn send_with(
        &mut self,
        encode: impl FnOnce(&mut LinkCore<Out, In>, &mut [u8]) -> Result<usize, EncodeError>,
    ) -> Result<(), LinkError<T::Error>> {
        let mut out = [0u8; MAX_ENCODED];
        let n = encode(&mut self.core, &mut out).map_err(LinkError::Encode)?;
        self.transport
            .send_frame(&out[..n])
            .map_err(LinkError::Transport)
    }

    /// Returns the next message that has arrived whole, or `None` when there is none
    /// yet. Bad frames are dropped and counted in [`Link::stats`].
    ///
    /// One call decodes at most [`POLL_BUDGET`] received bytes, so a peer that streams
    /// without pause (or sends nothing but garbage) cannot keep the caller inside
    /// `poll`: `None` then means "nothing whole yet", and the rest is decoded by the
    /// next calls. Bytes after a message stay in the inbox until the next call, so what
    /// the caller sends in between (a Welcome after a Hello) is in force for them. A
    /// transport that reports more bytes than the buffer it was given is broken; that
    /// is [`LinkError::RecvOverrun`], and those bytes are discarded.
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
                if let Some(received) = self.core.push(byte).map_err(LinkError::Fault)? {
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

    /// Drop counters of the receiving side.
    pub fn stats(&self) -> DropStats {
        self.core.stats()
    }

    /// Gives the transport back.
    pub fn release(self) -> T {
        self.transport
    }
}

impl<T: Transport> Link<T, ToExecutive, ToAgent> {
    /// The agent's end: sends its Hello (see [`LinkCore::hello`]).
    pub fn hello(&mut self, hello: &Hello, nonce: Nonce) -> Result<(), LinkError<T::Error>> {
        self.send_with(|core, out| core.hello(hello, nonce, out))
    }
}

impl<T: Transport> Link<T, ToAgent, ToExecutive> {
    /// The executive's end: answers the last Hello (see [`LinkCore::welcome`]).
    pub fn welcome(&mut self, nonce: Nonce) -> Result<(), LinkError<T::Error>> {
        self.send_with(|core, out| core.welcome(nonce, out))
    }
}

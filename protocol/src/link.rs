//! One end of an agent link as a sans-io core: bytes in, messages out; message in,
//! bytes out.
//!
//! [`LinkCore`] owns everything both ends of a link share: the framing's decoder and
//! encoder, the sender id and sequence numbers, signing and verification, the session
//! (`spec/protocol.md`, "Sessions"), the drop counters, and the text framing's rule
//! that a bad header ends the link. It never touches a socket or a clock: the caller
//! feeds it received bytes and writes out the bytes it encodes, and passes in the
//! nonces a session needs. The rover's blocking [`Link`] over a [`Transport`] and
//! the base station's async connection are thin loops around it, so a fix lands in
//! both at once.
//!
//! The same type serves the executive (sending [`ToAgent`], receiving
//! [`ToExecutive`]) and the agents (the other way round); the two handshake messages
//! have their own methods, [`LinkCore::hello`] on the agent's end and
//! [`LinkCore::welcome`] on the executive's.
//!
//! [`Transport`]: crate::transport::Transport

mod blocking;

use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::drops::{DropReason, DropStats};
use crate::frame::{self, Decoded, EncodeError, Envelope, FrameDecoder, MAX_FRAME, Signing};
use crate::message::{FiniteValues, Hello, Name, ToAgent, ToExecutive};
use crate::session::{Handshake, Nonce, Session, SessionId, SessionMessage};
use crate::signing::{Signer, Verifier};
use crate::text::{self, MAX_TEXT_FRAME, TextDecoder, TextMessage};

pub use blocking::{Link, LinkError, POLL_BUDGET};

/// Longest encoded frame of either framing: the buffer [`LinkCore::encode`] needs.
pub const MAX_ENCODED: usize = if MAX_FRAME > MAX_TEXT_FRAME {
    MAX_FRAME
} else {
    MAX_TEXT_FRAME
};

/// A message type one end of a link sends: either direction's enum.
pub trait Sendable: Serialize + TextMessage + SessionMessage {}

impl<M: Serialize + TextMessage + SessionMessage> Sendable for M {}

/// A message type one end of a link receives: either direction's enum.
pub trait Receivable: DeserializeOwned + TextMessage + FiniteValues + SessionMessage {}

impl<M: DeserializeOwned + TextMessage + FiniteValues + SessionMessage> Receivable for M {}

/// Which framing a link speaks (chosen per agent in the mission configuration, where
/// it is spelled `"binary"` or `"text"`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Framing {
    /// postcard + CRC + COBS frames (the default).
    #[default]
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

/// What ends a link: the bytes that follow cannot be trusted to mean anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum LinkFault {
    /// A text-framed peer sent a header that is not `%06d %02d\n`; the spec makes that
    /// an error for the whole connection.
    BadTextHeader,
}

impl core::fmt::Display for LinkFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadTextHeader => {
                f.write_str("bad text-framing header from the peer - closing the connection")
            }
        }
    }
}

impl core::error::Error for LinkFault {}

// Fixed-size by design: the rover has no allocator to box the text decoder, and a link
// holds exactly one decoder.
#[allow(clippy::large_enum_variant)]
enum Decoder<In> {
    Binary(FrameDecoder<In>),
    Text {
        decoder: TextDecoder<In>,
        failed: bool,
    },
}

/// The session state of one end of a signed link.
#[derive(Debug, Default)]
struct Sessions {
    /// The agent: the nonce of its last Hello, the only one a Welcome may answer. The
    /// executive: the nonce of the last verified Hello, until it is answered.
    hello: Option<Nonce>,
    /// The session frames are signed and checked in.
    open: Option<Session>,
    /// The executive: a session it has answered with a Welcome and in which no frame
    /// of the agent has arrived yet. A replayed Hello gets this far and no further.
    answered: Option<Session>,
    /// Sessions opened so far on this link.
    opened: u32,
}

impl Sessions {
    /// Judges one decoded frame: its signature, its session, its counter.
    fn admit<M: SessionMessage>(
        &mut self,
        frame: Decoded<'_, M>,
        verifier: Option<&Verifier>,
    ) -> Result<Envelope<M>, DropReason> {
        let Decoded {
            envelope,
            signed,
            signature,
        } = frame;
        let handshake = envelope.message.handshake();
        let Some(verifier) = verifier else {
            // Nothing is checked; a signed Welcome still tells a signing agent its
            // session.
            if let (Handshake::Welcome(id), Some(_)) = (handshake, signature)
                && self.hello == Some(id.agent)
            {
                self.open(Session::new(id));
            }
            return Ok(envelope);
        };
        let Some(sig) = signature else {
            return if verifier.requires_signatures() {
                Err(DropReason::Unsigned)
            } else {
                Ok(envelope)
            };
        };
        let check = |session: &SessionId| verifier.check(session, signed, &sig);
        match handshake {
            Handshake::Hello(Some(na)) => {
                check(&SessionId::opening(na))?;
                self.hello = Some(na);
            }
            // A signed Hello of this version always carries its nonce.
            Handshake::Hello(None) => return Err(DropReason::Undecodable),
            Handshake::Welcome(id) => {
                if self.hello != Some(id.agent) {
                    // Not an answer to this agent's last Hello: an old session's.
                    return Err(DropReason::BadSignature);
                }
                check(&id)?;
                let mut session = Session::new(id);
                session.accept(sig.counter)?;
                self.open(session);
            }
            Handshake::None => {
                if let Some(open) = self.open.as_mut().filter(|s| check(&s.id()).is_ok()) {
                    open.accept(sig.counter)?;
                } else if let Some(answered) =
                    self.answered.as_mut().filter(|s| check(&s.id()).is_ok())
                {
                    answered.accept(sig.counter)?;
                    // The first frame signed in the answered session: only a holder of
                    // the key can make it, so the session takes over.
                    if let Some(session) = self.answered.take() {
                        self.open(session);
                    }
                } else {
                    return Err(DropReason::BadSignature);
                }
            }
        }
        Ok(envelope)
    }

    fn open(&mut self, session: Session) {
        self.open = Some(session);
        self.hello = None;
        self.opened = self.opened.saturating_add(1);
    }
}

/// One end of a link: encodes `Out`, decodes `In`.
pub struct LinkCore<Out, In> {
    id: Name,
    seq: u32,
    decoder: Decoder<In>,
    signer: Option<Signer>,
    verifier: Option<Verifier>,
    sessions: Sessions,
    _out: core::marker::PhantomData<fn(Out)>,
}

impl<Out: Sendable, In: Receivable> LinkCore<Out, In> {
    /// A binary-framed end speaking as `id`, signing with `signer` when given and
    /// checking received frames with `verifier` when given.
    pub fn binary(id: Name, signer: Option<Signer>, verifier: Option<Verifier>) -> Self {
        Self::with_decoder(id, signer, verifier, Decoder::Binary(FrameDecoder::new()))
    }

    /// A text-framed (legacy) end; it carries no sender id, signature or session.
    pub fn text(id: Name) -> Self {
        let decoder = Decoder::Text {
            decoder: TextDecoder::new(),
            failed: false,
        };
        Self::with_decoder(id, None, None, decoder)
    }

    /// An end in `framing`; the text framing ignores `signer` and `verifier`, which the
    /// mission configuration never gives it.
    pub fn new(
        id: Name,
        framing: Framing,
        signer: Option<Signer>,
        verifier: Option<Verifier>,
    ) -> Self {
        match framing {
            Framing::Binary => Self::binary(id, signer, verifier),
            Framing::Text => Self::text(id),
        }
    }

    fn with_decoder(
        id: Name,
        signer: Option<Signer>,
        verifier: Option<Verifier>,
        decoder: Decoder<In>,
    ) -> Self {
        Self {
            id,
            seq: 0,
            decoder,
            signer,
            verifier,
            sessions: Sessions::default(),
            _out: core::marker::PhantomData,
        }
    }

    /// The framing this end speaks.
    pub fn framing(&self) -> Framing {
        match self.decoder {
            Decoder::Binary(_) => Framing::Binary,
            Decoder::Text { .. } => Framing::Text,
        }
    }

    /// Takes one received byte; returns a message when it completed one that the
    /// framing and the session accept. Everything else is dropped and counted in
    /// [`LinkCore::stats`]; only a bad text header is an error, and from then on every
    /// call is.
    pub fn push(&mut self, byte: u8) -> Result<Option<Received<In>>, LinkFault> {
        match &mut self.decoder {
            Decoder::Binary(frames) => {
                let (sessions, verifier) = (&mut self.sessions, self.verifier.as_ref());
                Ok(frames
                    .push_with(byte, |frame| sessions.admit(frame, verifier))
                    .map(|e| Received {
                        origin: Some((e.sender, e.seq)),
                        message: e.message,
                    }))
            }
            Decoder::Text { decoder, failed } => {
                if *failed {
                    return Err(LinkFault::BadTextHeader);
                }
                let bad_headers = decoder.stats().count(DropReason::BadHeader);
                let message = decoder.push(byte);
                if decoder.stats().count(DropReason::BadHeader) > bad_headers {
                    *failed = true;
                    return Err(LinkFault::BadTextHeader);
                }
                Ok(message.map(|message| Received {
                    origin: None,
                    message,
                }))
            }
        }
    }

    /// Takes a chunk of received bytes and hands every message in it to `on_message`.
    pub fn feed(
        &mut self,
        bytes: &[u8],
        mut on_message: impl FnMut(Received<In>),
    ) -> Result<(), LinkFault> {
        for &b in bytes {
            if let Some(m) = self.push(b)? {
                on_message(m);
            }
        }
        Ok(())
    }

    /// Encodes one message as a whole frame into `out` (at least [`MAX_ENCODED`]
    /// bytes for any message); returns the bytes written. On a signed link it is
    /// signed in the open session, and fails with [`EncodeError::NoSession`] before one
    /// is open.
    pub fn encode(&mut self, message: &Out, out: &mut [u8]) -> Result<usize, EncodeError> {
        if matches!(self.decoder, Decoder::Text { .. }) {
            return text::encode(message, out);
        }
        let signing = match &self.signer {
            None => None,
            Some(signer) => {
                if message.handshake() != Handshake::None {
                    return Err(EncodeError::Handshake);
                }
                let session = self.sessions.open.as_mut().ok_or(EncodeError::NoSession)?;
                Some(Signing {
                    signer,
                    session: session.id(),
                    counter: session.next_counter(),
                })
            }
        };
        encode_next(&self.id, &mut self.seq, message, signing, out)
    }

    /// Drop counters of the receiving side.
    pub fn stats(&self) -> DropStats {
        match &self.decoder {
            Decoder::Binary(d) => d.stats(),
            Decoder::Text { decoder, .. } => decoder.stats(),
        }
    }

    /// Whether this end signs its frames (a key was configured).
    pub fn is_signed(&self) -> bool {
        self.signer.is_some()
    }

    /// The session frames are signed in, once one is open.
    pub fn session(&self) -> Option<SessionId> {
        self.sessions.open.as_ref().map(Session::id)
    }

    /// How many sessions have opened on this link: on the agent's end, at each
    /// Welcome it accepted; on the executive's, at the first frame of the agent in a
    /// session it answered.
    pub fn sessions_opened(&self) -> u32 {
        self.sessions.opened
    }

    /// The executive's end: whether a Welcome it sent still waits for the agent's
    /// first frame in that session.
    pub fn awaits_first_frame(&self) -> bool {
        self.sessions.answered.is_some()
    }
}

/// Encodes `message` as the next frame from `id`, moving the sequence number on only
/// when it was encoded.
fn encode_next<M: Serialize>(
    id: &Name,
    seq: &mut u32,
    message: &M,
    signing: Option<Signing<'_>>,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let n = frame::encode(&Envelope::new(id.clone(), *seq, message), signing, out)?;
    *seq = seq.wrapping_add(1);
    Ok(n)
}

impl LinkCore<ToExecutive, ToAgent> {
    /// The agent's end: encodes its Hello. On a signed link the Hello carries `nonce`
    /// (fresh from the OS generator for every Hello) and starts a new session: the old
    /// one is over, and only a Welcome carrying this nonce opens the next. On an
    /// unsigned link the nonce is left out and no Welcome comes.
    pub fn hello(
        &mut self,
        hello: &Hello,
        nonce: Nonce,
        out: &mut [u8],
    ) -> Result<usize, EncodeError> {
        let mut hello = hello.clone();
        let signed = self.is_signed() && self.framing() == Framing::Binary;
        hello.nonce = signed.then_some(nonce);
        let message = ToExecutive::Hello(hello);
        let Some(signer) = self.signer.as_ref().filter(|_| signed) else {
            return self.encode(&message, out);
        };
        let signing = Signing {
            signer,
            session: SessionId::opening(nonce),
            counter: 0,
        };
        let n = encode_next(&self.id, &mut self.seq, &message, Some(signing), out)?;
        self.sessions.open = None;
        self.sessions.hello = Some(nonce);
        Ok(n)
    }
}

impl LinkCore<ToAgent, ToExecutive> {
    /// The executive's end: answers the last verified Hello with a Welcome carrying
    /// `nonce` (fresh from the OS generator), signed in the session it names. Frames
    /// go on in the session open before, if any, until the agent's first frame in
    /// the new one arrives. [`EncodeError::NoSession`] when no signed Hello waits for
    /// an answer.
    pub fn welcome(&mut self, nonce: Nonce, out: &mut [u8]) -> Result<usize, EncodeError> {
        let na = self.sessions.hello.ok_or(EncodeError::NoSession)?;
        let signer = self.signer.as_ref().ok_or(EncodeError::NoSession)?;
        let mut session = Session::new(SessionId {
            agent: na,
            executive: nonce,
        });
        let signing = Signing {
            signer,
            session: session.id(),
            counter: session.next_counter(),
        };
        let message = ToAgent::Welcome {
            agent_nonce: na,
            executive_nonce: nonce,
        };
        let n = encode_next(&self.id, &mut self.seq, &message, Some(signing), out)?;
        self.sessions.hello = None;
        self.sessions.answered = Some(session);
        Ok(n)
    }
}

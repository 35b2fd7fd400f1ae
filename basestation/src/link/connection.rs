//! An async connection: bytes from a socket or serial port in, whole messages out
//! (the shape of mini-redis's `Connection`).
//!
//! Reading only awaits the stream's `read`, then decodes synchronously, so
//! [`Connection::read_message`] is cancel-safe and can sit in a `select!` next to an
//! outbound queue.

use std::collections::VecDeque;
use std::time::{SystemTime, UNIX_EPOCH};

use std::sync::{Arc, Mutex, PoisonError};

use protocol::frame::{self, Envelope, MAX_FRAME};
use protocol::text::{self, MAX_TEXT_FRAME, TextDecoder, TextMessage};
use protocol::{DropReason, DropStats, FiniteValues, Framing, Name, Signer, Verifier};
use serde::Serialize;
use serde::de::DeserializeOwned;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

/// Bytes read from the stream per call.
const READ_CHUNK: usize = 4096;

/// Why a connection failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    /// The socket or serial port failed.
    #[error("link i/o failed: {0}")]
    Io(#[from] std::io::Error),
    /// A message could not be encoded (a name with a space in the text framing, ...).
    #[error("cannot encode message: {0}")]
    Encode(protocol::frame::EncodeError),
    /// A text-framed peer sent a header that is not `%06d %02d\n`; the spec makes that
    /// fatal for the connection.
    #[error("bad text-framing header from the peer - closing the connection")]
    BadTextHeader,
}

/// A message as it arrived, with the sender's id and sequence number when the
/// framing carries them.
#[derive(Debug, Clone, PartialEq)]
pub struct Inbound<M> {
    /// Sender id and sequence number (binary framing only).
    pub origin: Option<(Name, u32)>,
    /// The message.
    pub message: M,
}

/// Splits the binary framing at each 0x00 and decodes with a verifier shared with
/// the agent's registry entry, so its replay window survives reconnects.
struct BinaryDecoder {
    buf: Vec<u8>,
    overflowed: bool,
    stats: DropStats,
    verifier: Option<SharedVerifier>,
}

/// A verifier kept per agent for the whole mission.
pub type SharedVerifier = Arc<Mutex<Verifier>>;

impl BinaryDecoder {
    fn push<In: DeserializeOwned + FiniteValues>(&mut self, byte: u8) -> Option<Envelope<In>> {
        if byte != frame::DELIMITER {
            if self.buf.len() < MAX_FRAME {
                self.buf.push(byte);
            } else {
                self.overflowed = true;
            }
            return None;
        }
        if std::mem::replace(&mut self.overflowed, false) {
            self.stats.record(DropReason::TooLong);
            self.buf.clear();
            return None;
        }
        if self.buf.is_empty() {
            return None;
        }
        let result = match &self.verifier {
            Some(v) => {
                let mut guard = v.lock().unwrap_or_else(PoisonError::into_inner);
                frame::decode(&mut self.buf, Some(&mut guard))
            }
            None => frame::decode(&mut self.buf, None),
        };
        self.buf.clear();
        result.map_err(|r| self.stats.record(r)).ok()
    }
}

enum Decoder<In> {
    Binary(BinaryDecoder),
    Text(Box<TextDecoder<In>>),
}

/// Microseconds since the Unix epoch: the signing timestamp, which must keep growing
/// across reconnects and restarts.
pub fn signing_clock_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// One link end over an async byte stream: sends `Out`, receives `In`.
pub struct Connection<S, Out, In> {
    stream: S,
    id: Name,
    seq: u32,
    signer: Option<Signer>,
    decoder: Decoder<In>,
    ready: VecDeque<Inbound<In>>,
    buf: Box<[u8; READ_CHUNK]>,
    out: Vec<u8>,
    _out: std::marker::PhantomData<fn(Out)>,
}

impl<S, Out, In> Connection<S, Out, In>
where
    S: AsyncRead + AsyncWrite + Unpin,
    Out: Serialize + TextMessage,
    In: DeserializeOwned + TextMessage + FiniteValues,
{
    /// A connection speaking as `id` in `framing`; in the binary framing it signs with
    /// `signer` and checks received frames with `verifier` when they are given.
    pub fn new(
        stream: S,
        id: Name,
        framing: Framing,
        signer: Option<Signer>,
        verifier: Option<SharedVerifier>,
    ) -> Self {
        let decoder = match framing {
            Framing::Binary => Decoder::Binary(BinaryDecoder {
                buf: Vec::with_capacity(MAX_FRAME),
                overflowed: false,
                stats: DropStats::default(),
                verifier,
            }),
            Framing::Text => Decoder::Text(Box::new(TextDecoder::new())),
        };
        Self {
            stream,
            id,
            seq: 0,
            signer,
            decoder,
            ready: VecDeque::new(),
            buf: Box::new([0; READ_CHUNK]),
            out: vec![0; MAX_FRAME.max(MAX_TEXT_FRAME)],
            _out: std::marker::PhantomData,
        }
    }

    /// The framing this connection speaks.
    pub fn framing(&self) -> Framing {
        match self.decoder {
            Decoder::Binary(_) => Framing::Binary,
            Decoder::Text(_) => Framing::Text,
        }
    }

    /// Feeds bytes that were read before this connection existed (the handshake's
    /// leftovers).
    pub fn feed(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let ready = &mut self.ready;
        match &mut self.decoder {
            Decoder::Binary(d) => {
                for &b in bytes {
                    if let Some(e) = d.push::<In>(b) {
                        ready.push_back(Inbound {
                            origin: Some((e.sender, e.seq)),
                            message: e.message,
                        });
                    }
                }
            }
            Decoder::Text(d) => {
                // Only a bad header is fatal; a well-framed message that does not parse
                // is dropped and counted like any other bad frame.
                let bad_headers = d.stats().count(DropReason::BadHeader);
                d.feed(bytes, |message| {
                    ready.push_back(Inbound {
                        origin: None,
                        message,
                    })
                });
                if d.stats().count(DropReason::BadHeader) > bad_headers {
                    return Err(LinkError::BadTextHeader);
                }
            }
        }
        Ok(())
    }

    /// The next whole message; `Ok(None)` when the peer closed the stream cleanly.
    /// Bad frames are dropped and counted in [`Connection::drops`].
    pub async fn read_message(&mut self) -> Result<Option<Inbound<In>>, LinkError> {
        loop {
            if let Some(m) = self.ready.pop_front() {
                return Ok(Some(m));
            }
            let n = self.stream.read(&mut self.buf[..]).await?;
            if n == 0 {
                return Ok(None);
            }
            let chunk = self.buf[..n].to_vec();
            self.feed(&chunk)?;
        }
    }

    /// Encodes, signs when configured, and writes one message.
    pub async fn write_message(&mut self, message: &Out) -> Result<(), LinkError> {
        let n = match self.decoder {
            Decoder::Binary(_) => {
                let envelope = Envelope::new(self.id.clone(), self.seq, message);
                let signer = self.signer.as_mut().map(|s| (s, signing_clock_us()));
                frame::encode(&envelope, signer, &mut self.out)
            }
            Decoder::Text(_) => text::encode(message, &mut self.out),
        }
        .map_err(LinkError::Encode)?;
        self.stream.write_all(&self.out[..n]).await?;
        self.stream.flush().await?;
        self.seq = self.seq.wrapping_add(1);
        Ok(())
    }

    /// Writes bytes as they are: for tests that tamper with or replay frames.
    pub async fn write_raw(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        self.stream.write_all(bytes).await?;
        self.stream.flush().await?;
        Ok(())
    }

    /// The drop counters of the receiving side.
    pub fn drops(&self) -> DropStats {
        match &self.decoder {
            Decoder::Binary(d) => d.stats,
            Decoder::Text(d) => d.stats(),
        }
    }

    /// Gives the stream back.
    pub fn into_inner(self) -> S {
        self.stream
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Key, ToAgent, ToExecutive, Update, name};

    fn update(x: f32) -> ToExecutive {
        ToExecutive::Update(Update {
            x,
            y: 2.0,
            heading: 0.0,
            speed: 1.0,
            energy: 100.0,
            astronaut: None,
        })
    }

    #[tokio::test]
    async fn binary_messages_cross_a_duplex_pipe_in_order() {
        let (a, b) = tokio::io::duplex(4096);
        let id = name("rover1").unwrap();
        let mut agent: Connection<_, ToExecutive, ToAgent> =
            Connection::new(a, id.clone(), Framing::Binary, None, None);
        let mut exec: Connection<_, ToAgent, ToExecutive> =
            Connection::new(b, name("basestation").unwrap(), Framing::Binary, None, None);
        agent.write_message(&update(1.0)).await.unwrap();
        agent.write_message(&update(2.0)).await.unwrap();
        let first = exec.read_message().await.unwrap().unwrap();
        let second = exec.read_message().await.unwrap().unwrap();
        assert_eq!(first.origin, Some((id.clone(), 0)));
        assert_eq!(first.message, update(1.0));
        assert_eq!(second.origin, Some((id, 1)));
        assert_eq!(second.message, update(2.0));
    }

    #[tokio::test]
    async fn text_framing_carries_the_same_messages_without_an_origin() {
        let (a, b) = tokio::io::duplex(1024);
        let mut agent: Connection<_, ToExecutive, ToAgent> =
            Connection::new(a, name("astronaut0").unwrap(), Framing::Text, None, None);
        let mut exec: Connection<_, ToAgent, ToExecutive> =
            Connection::new(b, name("basestation").unwrap(), Framing::Text, None, None);
        agent.write_message(&update(3.5)).await.unwrap();
        let got = exec.read_message().await.unwrap().unwrap();
        assert_eq!(got.origin, None);
        assert_eq!(got.message, update(3.5));
    }

    #[tokio::test]
    async fn a_frame_signed_with_another_key_is_dropped_and_counted() {
        let (a, b) = tokio::io::duplex(1024);
        let mut agent: Connection<_, ToExecutive, ToAgent> = Connection::new(
            a,
            name("rover1").unwrap(),
            Framing::Binary,
            Some(Signer::new(Key::new([7; 32]))),
            None,
        );
        let mut exec: Connection<_, ToAgent, ToExecutive> = Connection::new(
            b,
            name("basestation").unwrap(),
            Framing::Binary,
            None,
            Some(Arc::new(Mutex::new(Verifier::new(Key::new([8; 32]), true)))),
        );
        agent.write_message(&update(1.0)).await.unwrap();
        drop(agent);
        assert_eq!(exec.read_message().await.unwrap(), None);
        assert_eq!(exec.drops().count(protocol::DropReason::BadSignature), 1);
    }

    #[tokio::test]
    async fn a_bad_text_header_closes_the_connection_with_a_reason() {
        let (mut a, b) = tokio::io::duplex(1024);
        let mut exec: Connection<_, ToAgent, ToExecutive> =
            Connection::new(b, name("basestation").unwrap(), Framing::Text, None, None);
        a.write_all(b"hello there\n").await.unwrap();
        assert!(matches!(
            exec.read_message().await,
            Err(LinkError::BadTextHeader)
        ));
    }

    #[tokio::test]
    async fn a_well_framed_text_message_that_does_not_parse_is_dropped_not_fatal() {
        let (mut a, b) = tokio::io::duplex(1024);
        let mut exec: Connection<_, ToAgent, ToExecutive> =
            Connection::new(b, name("basestation").unwrap(), Framing::Text, None, None);
        // Type 07 does not exist; the frame ends exactly at the end of the write.
        a.write_all(b"000003 07\nabc").await.unwrap();
        let first =
            tokio::time::timeout(std::time::Duration::from_millis(50), exec.read_message()).await;
        assert!(first.is_err(), "still waiting for a message: {first:?}");
        let mut good = [0u8; MAX_TEXT_FRAME];
        let n = text::encode(&update(2.0), &mut good).unwrap();
        a.write_all(&good[..n]).await.unwrap();
        let got = exec.read_message().await.unwrap().expect("the next frame");
        assert_eq!(got.message, update(2.0));
        assert_eq!(exec.drops().count(DropReason::Undecodable), 1);
    }
}

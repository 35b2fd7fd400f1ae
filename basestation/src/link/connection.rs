//! An async connection: bytes from a socket or serial port in, whole messages out
//! (the shape of mini-redis's `Connection`), as a thin loop around protocol's
//! sans-io [`LinkCore`], the same core the rover's blocking link uses.
//!
//! Reading only awaits the stream's `read`, then decodes synchronously, so
//! [`Connection::read_message`] is cancel-safe and can sit in a `select!` next to an
//! outbound queue. Received bytes are decoded one message at a time, so what is sent
//! in answer to a message (a Welcome to a Hello) is in force for the bytes after it.

use protocol::frame::EncodeError;
use protocol::link::{MAX_ENCODED, Receivable, Sendable};
use protocol::session::{NonceError, fresh_nonce};
use protocol::{
    DropStats, Framing, Hello, Key, LinkCore, LinkFault, Name, Received, Signer, ToAgent,
    ToExecutive, Verifier,
};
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
    /// A message could not be encoded (a name with a space in the text framing, no
    /// session yet on a signed link, ...).
    #[error("cannot encode message: {0}")]
    Encode(EncodeError),
    /// The peer broke the framing beyond repair.
    #[error("{0}")]
    Fault(#[from] LinkFault),
    /// No nonce for a Hello or Welcome.
    #[error("{0}")]
    Nonce(#[from] NonceError),
}

/// The link end for `id` in `framing`: with a key it signs, and requires signatures
/// on what it receives (`spec/protocol.md`, "Link safety").
pub fn link_core<Out: Sendable, In: Receivable>(
    id: Name,
    framing: Framing,
    key: Option<Key>,
) -> LinkCore<Out, In> {
    let verifier = key.clone().map(|k| Verifier::new(k, true));
    LinkCore::new(id, framing, key.map(Signer::new), verifier)
}

/// One link end over an async byte stream: sends `Out`, receives `In`.
pub struct Connection<S, Out, In> {
    stream: S,
    core: LinkCore<Out, In>,
    /// Received bytes not yet decoded, from `inbox_pos` on.
    inbox: Vec<u8>,
    inbox_pos: usize,
    buf: Box<[u8; READ_CHUNK]>,
    out: Vec<u8>,
}

impl<S: AsyncRead + AsyncWrite + Unpin, Out: Sendable, In: Receivable> Connection<S, Out, In> {
    /// A connection with `core` as its end of the link.
    pub fn new(stream: S, core: LinkCore<Out, In>) -> Self {
        let out = vec![0; MAX_ENCODED];
        let buf = Box::new([0; READ_CHUNK]);
        Self {
            stream,
            core,
            inbox: Vec::new(),
            inbox_pos: 0,
            buf,
            out,
        }
    }

    /// A connection speaking as `id` in `framing`, signed with `key` when given (see
    /// [`link_core`]).
    pub fn open(stream: S, id: Name, framing: Framing, key: Option<Key>) -> Self {
        Self::new(stream, link_core(id, framing, key))
    }

    /// The framing this connection speaks.
    pub fn framing(&self) -> Framing {
        self.core.framing()
    }

    /// The link end inside, for its session state.
    pub fn core(&self) -> &LinkCore<Out, In> {
        &self.core
    }

    /// Queues bytes that were read before this connection existed (the handshake's).
    pub fn feed(&mut self, bytes: &[u8]) {
        self.inbox.extend_from_slice(bytes);
    }

    /// The next whole message among the bytes already received, without reading.
    pub fn next_buffered(&mut self) -> Result<Option<Received<In>>, LinkError> {
        while let Some(&byte) = self.inbox.get(self.inbox_pos) {
            self.inbox_pos += 1;
            if let Some(m) = self.core.push(byte)? {
                return Ok(Some(m));
            }
        }
        self.inbox.clear();
        self.inbox_pos = 0;
        Ok(None)
    }

    /// The next whole message; `Ok(None)` when the peer closed the stream cleanly.
    /// Bad frames are dropped and counted in [`Connection::drops`].
    pub async fn read_message(&mut self) -> Result<Option<Received<In>>, LinkError> {
        loop {
            if let Some(m) = self.next_buffered()? {
                return Ok(Some(m));
            }
            let n = self.stream.read(&mut self.buf[..]).await?;
            if n == 0 {
                return Ok(None);
            }
            self.inbox.extend_from_slice(&self.buf[..n]);
        }
    }

    /// Encodes, signs when configured, and writes one message.
    pub async fn write_message(&mut self, message: &Out) -> Result<(), LinkError> {
        self.write_with(|core, out| core.encode(message, out)).await
    }

    /// Writes the frame `encode` makes with the core.
    async fn write_with(
        &mut self,
        encode: impl FnOnce(&mut LinkCore<Out, In>, &mut [u8]) -> Result<usize, EncodeError>,
    ) -> Result<(), LinkError> {
        let n = encode(&mut self.core, &mut self.out).map_err(LinkError::Encode)?;
        self.stream.write_all(&self.out[..n]).await?;
        Ok(self.stream.flush().await?)
    }

    /// Writes bytes as they are: for tests that tamper with or replay frames.
    pub async fn write_raw(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        self.stream.write_all(bytes).await?;
        Ok(self.stream.flush().await?)
    }

    /// The drop counters of the receiving side.
    pub fn drops(&self) -> DropStats {
        self.core.stats()
    }

    /// Gives the stream back.
    pub fn into_inner(self) -> S {
        self.stream
    }
}

impl<S: AsyncRead + AsyncWrite + Unpin> Connection<S, ToExecutive, ToAgent> {
    /// The agent's end: says Hello, with a fresh nonce from the OS generator on a
    /// signed link (which starts a new session).
    pub async fn say_hello(&mut self, hello: &Hello) -> Result<(), LinkError> {
        let nonce = fresh_nonce()?;
        self.write_with(|core, out| core.hello(hello, nonce, out))
            .await
    }
}

impl<S: AsyncRead + AsyncWrite + Unpin> Connection<S, ToAgent, ToExecutive> {
    /// The executive's end: answers the last signed Hello with a Welcome carrying a
    /// fresh nonce from the OS generator.
    pub async fn welcome(&mut self) -> Result<(), LinkError> {
        let nonce = fresh_nonce()?;
        self.write_with(|core, out| core.welcome(nonce, out)).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::text::{self, MAX_TEXT_FRAME};
    use protocol::{AgentKind, DropReason, Update, name};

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

    fn hello() -> Hello {
        Hello {
            name: name("rover1").unwrap(),
            kind: AgentKind::Rover,
            competences: Default::default(),
            protocol_version: protocol::PROTOCOL_VERSION,
            nonce: None,
        }
    }

    type AgentEnd<S> = Connection<S, ToExecutive, ToAgent>;
    type ExecutiveEnd<S> = Connection<S, ToAgent, ToExecutive>;

    #[tokio::test]
    async fn binary_messages_cross_a_duplex_pipe_in_order() {
        let (a, b) = tokio::io::duplex(4096);
        let id = name("rover1").unwrap();
        let mut agent: AgentEnd<_> = Connection::open(a, id.clone(), Framing::Binary, None);
        let mut exec: ExecutiveEnd<_> =
            Connection::open(b, name("basestation").unwrap(), Framing::Binary, None);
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
    async fn a_signed_pair_opens_a_session_and_then_talks_both_ways() {
        let (a, b) = tokio::io::duplex(4096);
        let key = Some(Key::new([7; 32]));
        let mut agent: AgentEnd<_> =
            Connection::open(a, name("rover1").unwrap(), Framing::Binary, key.clone());
        let mut exec: ExecutiveEnd<_> =
            Connection::open(b, name("basestation").unwrap(), Framing::Binary, key);
        agent.say_hello(&hello()).await.unwrap();
        let got = exec.read_message().await.unwrap().unwrap();
        assert!(matches!(
            got.message,
            ToExecutive::Hello(Hello { nonce: Some(_), .. })
        ));
        exec.welcome().await.unwrap();
        let got = agent.read_message().await.unwrap().unwrap();
        assert!(matches!(got.message, ToAgent::Welcome { .. }));
        agent.write_message(&update(1.0)).await.unwrap();
        assert_eq!(
            exec.read_message().await.unwrap().unwrap().message,
            update(1.0)
        );
        exec.write_message(&ToAgent::Stop).await.unwrap();
        assert_eq!(
            agent.read_message().await.unwrap().unwrap().message,
            ToAgent::Stop
        );
        assert_eq!(exec.core().session(), agent.core().session());
    }

    #[tokio::test]
    async fn text_framing_carries_the_same_messages_without_an_origin() {
        let (a, b) = tokio::io::duplex(1024);
        let mut agent: AgentEnd<_> =
            Connection::open(a, name("astronaut0").unwrap(), Framing::Text, None);
        let mut exec: ExecutiveEnd<_> =
            Connection::open(b, name("basestation").unwrap(), Framing::Text, None);
        agent.write_message(&update(3.5)).await.unwrap();
        let got = exec.read_message().await.unwrap().unwrap();
        assert_eq!(got.origin, None);
        assert_eq!(got.message, update(3.5));
    }

    #[tokio::test]
    async fn a_hello_signed_with_another_key_is_dropped_and_counted() {
        let (a, b) = tokio::io::duplex(1024);
        let mut agent: AgentEnd<_> = Connection::open(
            a,
            name("rover1").unwrap(),
            Framing::Binary,
            Some(Key::new([7; 32])),
        );
        let mut exec: ExecutiveEnd<_> = Connection::open(
            b,
            name("basestation").unwrap(),
            Framing::Binary,
            Some(Key::new([8; 32])),
        );
        agent.say_hello(&hello()).await.unwrap();
        drop(agent);
        assert_eq!(exec.read_message().await.unwrap(), None);
        assert_eq!(exec.drops().count(DropReason::BadSignature), 1);
    }

    #[tokio::test]
    async fn a_bad_text_header_closes_the_connection_with_a_reason() {
        let (mut a, b) = tokio::io::duplex(1024);
        let mut exec: ExecutiveEnd<_> =
            Connection::open(b, name("basestation").unwrap(), Framing::Text, None);
        a.write_all(b"hello there\n").await.unwrap();
        assert!(matches!(
            exec.read_message().await,
            Err(LinkError::Fault(LinkFault::BadTextHeader))
        ));
    }

    #[tokio::test]
    async fn a_well_framed_text_message_that_does_not_parse_is_dropped_not_fatal() {
        let (mut a, b) = tokio::io::duplex(1024);
        let mut exec: ExecutiveEnd<_> =
            Connection::open(b, name("basestation").unwrap(), Framing::Text, None);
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

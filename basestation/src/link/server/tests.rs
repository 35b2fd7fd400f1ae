//! The link server with real links: registration and refusals over in-memory streams,
//! and sessions (`spec/protocol.md`, "Sessions") against the server listening on
//! 127.0.0.1:0, with recorded traffic replayed by an attacker.

use std::pin::Pin;
use std::task::{Context, Poll};

use tokio::io::{AsyncReadExt, AsyncWriteExt, ReadBuf};
use tokio::net::TcpStream;

use super::*;
use crate::link::Connection;
use protocol::{AgentKind, DropReason, Hello, Key};

type AgentEnd<S> = Connection<S, ToExecutive, ToAgent>;

const KEY: Key = Key::new([0x4b; 32]);
/// Any one step of these tests; far above what it needs.
const PATIENCE: Duration = Duration::from_secs(5);

fn hello(id: &str, kind: AgentKind) -> Hello {
    Hello {
        name: protocol::name(id).unwrap(),
        kind,
        competences: Default::default(),
        protocol_version: PROTOCOL_VERSION,
        nonce: None,
    }
}

fn rover1() -> Hello {
    hello("rover1", AgentKind::Rover)
}

fn arrived(x: f32) -> ToExecutive {
    ToExecutive::Arrived { x, y: 0.0 }
}

/// The next event, within [`PATIENCE`].
async fn next(rx: &mut mpsc::Receiver<LinkEvent>) -> LinkEvent {
    tokio::time::timeout(PATIENCE, rx.recv())
        .await
        .expect("an event in time")
        .expect("the server is running")
}

/// Starts a link over an in-memory byte stream (what a serial radio is to the
/// server) and says `first` on it.
async fn link(server: &Arc<LinkServer>, first: &Hello) -> AgentEnd<tokio::io::DuplexStream> {
    let (agent, base) = tokio::io::duplex(4096);
    let s = Arc::clone(server);
    tokio::spawn(async move { s.handle(base, "radio".into()).await });
    let mut c = Connection::open(agent, first.name.clone(), Framing::Binary, None);
    c.say_hello(first).await.unwrap();
    c
}

#[tokio::test]
async fn registers_a_hello_and_refuses_unknown_wrong_kind_and_duplicate_agents() {
    let mission = Mission::loopback(
        crate::planner::builtin::scenario("thesis-base").unwrap(),
        1.0,
    );
    let (tx, mut rx) = mpsc::channel(16);
    let server = LinkServer::new(&mission, tx, MissionLog::disabled());

    let mut rover = link(&server, &rover1()).await;
    let LinkEvent::Connected { agent, outbox, .. } = next(&mut rx).await else {
        panic!("rover1 not registered")
    };
    assert_eq!(agent, "rover1");
    outbox.send(ToAgent::Stop).await.unwrap();
    assert_eq!(
        rover.read_message().await.unwrap().unwrap().message,
        ToAgent::Stop
    );

    for (id, kind, why) in [
        ("rover1", AgentKind::Rover, "duplicate"),
        ("rover9", AgentKind::Rover, "unknown agent"),
        ("rover2", AgentKind::Astronaut, "wrong kind"),
    ] {
        let _c = link(&server, &hello(id, kind)).await;
        match next(&mut rx).await {
            LinkEvent::Refused { reason, .. } => {
                assert!(reason.contains(why), "{id}: {reason}")
            }
            other => panic!("{id} should be refused, got {other:?}"),
        }
    }
}

#[tokio::test]
async fn a_serial_radio_reopened_under_a_talking_agent_is_taken_up_without_a_hello() {
    let mission = Mission::loopback(
        crate::planner::builtin::scenario("thesis-base").unwrap(),
        1.0,
    );
    let (tx, mut rx) = mpsc::channel(16);
    let server = LinkServer::new(&mission, tx, MissionLog::disabled());
    let resume = resume_for(&mission, "rover1", Framing::Binary).expect("rover1 is in it");
    let (agent, base) = tokio::io::duplex(4096);
    let s = Arc::clone(&server);
    tokio::spawn(async move {
        s.handle_resumable(base, "serial radio".into(), Some(&resume))
            .await
    });
    let mut c: AgentEnd<_> = Connection::open(
        agent,
        protocol::name("rover1").unwrap(),
        Framing::Binary,
        None,
    );
    // The agent goes on with what it was doing: updates, no Hello.
    c.write_message(&arrived(1.0)).await.unwrap();
    c.write_message(&arrived(2.0)).await.unwrap();
    let LinkEvent::Connected { agent, outbox, .. } = next(&mut rx).await else {
        panic!("rover1 not taken up")
    };
    assert_eq!(agent, "rover1");
    // The frame it was taken up at is not lost.
    for want in [arrived(1.0), arrived(2.0)] {
        let LinkEvent::Message { message, .. } = next(&mut rx).await else {
            panic!("no message after the take-up")
        };
        assert_eq!(message, want);
    }
    outbox.send(ToAgent::Stop).await.unwrap();
    assert_eq!(
        c.read_message().await.unwrap().unwrap().message,
        ToAgent::Stop
    );
}

/// A byte stream that keeps a copy of everything written to it and read from it.
struct Tap<S> {
    inner: S,
    written: Arc<Mutex<Vec<u8>>>,
    read: Arc<Mutex<Vec<u8>>>,
}

impl<S> Tap<S> {
    fn new(inner: S) -> Self {
        Self {
            inner,
            written: Arc::default(),
            read: Arc::default(),
        }
    }
}

fn copy(bytes: &Mutex<Vec<u8>>) -> Vec<u8> {
    bytes.lock().unwrap_or_else(PoisonError::into_inner).clone()
}

impl<S: AsyncRead + Unpin> AsyncRead for Tap<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let polled = Pin::new(&mut self.inner).poll_read(cx, buf);
        let got = buf.filled()[before..].to_vec();
        self.read
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .extend(got);
        polled
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Tap<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let polled = Pin::new(&mut self.inner).poll_write(cx, buf);
        if let Poll::Ready(Ok(n)) = polled {
            self.written
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .extend_from_slice(&buf[..n]);
        }
        polled
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// A base station whose link server listens on 127.0.0.1:0.
struct BaseStation {
    addr: std::net::SocketAddr,
    events: mpsc::Receiver<LinkEvent>,
}

/// A loopback mission in which rover1 signs with [`KEY`]; a Welcome waits at most
/// `hello_timeout_s` for the session's first frame.
fn signed_mission(hello_timeout_s: f64) -> Mission {
    let mut m = Mission::loopback(
        crate::planner::builtin::scenario("thesis-base").unwrap(),
        1.0,
    );
    m.monitor.hello_timeout_s = hello_timeout_s;
    m.agents
        .iter_mut()
        .find(|a| a.id == "rover1")
        .expect("rover1 is in the scenario")
        .key = Some(KEY);
    m
}

async fn base_station(mission: &Mission) -> BaseStation {
    let listener = TcpListener::bind(("127.0.0.1", 0)).await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, events) = mpsc::channel(256);
    let server = LinkServer::new(mission, tx, MissionLog::disabled());
    tokio::spawn(server.serve_tcp(listener, std::future::pending()));
    BaseStation { addr, events }
}

/// A signed rover1 on a TCP connection to a base station, its session open and its
/// place taken, with a recorder on its link.
struct SignedRover {
    link: AgentEnd<Tap<TcpStream>>,
    /// Its messages' way in at the server.
    outbox: mpsc::Sender<ToAgent>,
    /// The server's number for its connection.
    conn: u64,
    /// Everything it sent.
    written: Arc<Mutex<Vec<u8>>>,
    /// Everything it received.
    read: Arc<Mutex<Vec<u8>>>,
}

/// rover1's signed end of a link over `stream`.
fn signed_end<S: AsyncRead + AsyncWrite + Unpin>(stream: S) -> AgentEnd<S> {
    Connection::open(
        stream,
        protocol::name("rover1").unwrap(),
        Framing::Binary,
        Some(KEY),
    )
}

/// Says Hello, takes the Welcome and sends `first`, the new session's first frame.
async fn open_session<S: AsyncRead + AsyncWrite + Unpin>(
    rover: &mut AgentEnd<S>,
    first: ToExecutive,
) {
    rover.say_hello(&rover1()).await.unwrap();
    let welcome = rover.read_message().await.unwrap().expect("a Welcome");
    assert!(
        matches!(welcome.message, ToAgent::Welcome { .. }),
        "{welcome:?}"
    );
    rover.write_message(&first).await.unwrap();
}

async fn signed_rover(base: &mut BaseStation) -> SignedRover {
    let tap = Tap::new(TcpStream::connect(base.addr).await.unwrap());
    let (written, read) = (Arc::clone(&tap.written), Arc::clone(&tap.read));
    let mut link = signed_end(tap);
    open_session(&mut link, arrived(0.0)).await;
    let LinkEvent::Connected {
        agent,
        outbox,
        conn,
        ..
    } = next(&mut base.events).await
    else {
        panic!("rover1 did not take its place")
    };
    assert_eq!(agent, "rover1");
    let first = next(&mut base.events).await;
    assert!(
        matches!(&first, LinkEvent::Message { message, .. } if *message == arrived(0.0)),
        "{first:?}"
    );
    SignedRover {
        link,
        outbox,
        conn,
        written,
        read,
    }
}

impl SignedRover {
    /// The executive sends a Stop on this link, and the rover takes it.
    async fn takes_a_stop(&mut self) {
        self.outbox.send(ToAgent::Stop).await.unwrap();
        let got = self.link.read_message().await.unwrap().expect("the Stop");
        assert_eq!(got.message, ToAgent::Stop);
    }
}

/// A fresh base station flying [`signed_mission`] with a short Welcome wait, and a
/// signed rover1 in its place.
async fn base_with_signed_rover() -> (BaseStation, SignedRover) {
    let mut base = base_station(&signed_mission(0.5)).await;
    let rover = signed_rover(&mut base).await;
    (base, rover)
}

/// The reason of the next refusal, skipping nothing: any other event fails.
async fn refusal(base: &mut BaseStation) -> String {
    match next(&mut base.events).await {
        LinkEvent::Refused { reason, .. } => reason,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[tokio::test]
async fn a_signed_agents_traffic_replayed_to_a_fresh_base_station_is_refused_and_counted() {
    let mission = signed_mission(0.5);
    let mut first = base_station(&mission).await;
    let mut rover = signed_rover(&mut first).await;
    for i in 1..=4 {
        rover.link.write_message(&arrived(i as f32)).await.unwrap();
        assert!(matches!(
            next(&mut first.events).await,
            LinkEvent::Message { .. }
        ));
    }
    let recorded = copy(&rover.written);

    // The same mission and key, a new base station: the recording is its Hello and
    // five frames of a session this base station never opened.
    let mut second = base_station(&mission).await;
    let mut attacker = TcpStream::connect(second.addr).await.unwrap();
    attacker.write_all(&recorded).await.unwrap();
    let reason = refusal(&mut second).await;
    assert!(
        reason.contains("no frame signed in the new session"),
        "{reason}"
    );
    assert!(
        reason.contains("bad signature: 5"),
        "every replayed frame counted: {reason}"
    );
    assert!(
        second.events.try_recv().is_err(),
        "rover1 never took a place"
    );
}

#[tokio::test]
async fn a_frame_the_executive_sent_in_one_session_is_refused_by_the_agent_in_the_next() {
    let (mut base, mut rover) = base_with_signed_rover().await;
    let goto = ToAgent::Goto { x: 9.0, y: 9.0 };
    rover.outbox.send(goto.clone()).await.unwrap();
    let got = rover.link.read_message().await.unwrap().expect("the Goto");
    assert_eq!(got.message, goto);
    // Session 1's Welcome and Goto, as a recorder on the link heard them.
    let recorded = copy(&rover.read);
    drop(rover);
    assert!(matches!(
        next(&mut base.events).await,
        LinkEvent::Disconnected { .. }
    ));

    let mut rover = signed_rover(&mut base).await;
    // The recording arrives at the agent as if from the executive.
    rover.link.feed(&recorded);
    assert_eq!(
        rover.link.next_buffered().unwrap(),
        None,
        "nothing of session 1 gets in"
    );
    assert_eq!(rover.link.drops().count(DropReason::BadSignature), 2);
    // Session 2's own frames still do.
    rover.takes_a_stop().await;
}

#[tokio::test]
async fn an_agent_restarted_with_its_clock_set_back_is_accepted_at_once() {
    let (mut base, mut rover) = base_with_signed_rover().await;
    let first_conn = rover.conn;
    // Long enough a life that a timestamp-based counter would be far ahead of a
    // rebooted clock's.
    for i in 0..100 {
        rover.link.write_message(&arrived(i as f32)).await.unwrap();
    }
    for _ in 0..100 {
        assert!(matches!(
            next(&mut base.events).await,
            LinkEvent::Message { .. }
        ));
    }
    drop(rover);
    assert!(matches!(
        next(&mut base.events).await,
        LinkEvent::Disconnected { .. }
    ));

    // The reboot: a new link end whose counter starts at 1 again.
    let started = Instant::now();
    let mut rover = signed_rover(&mut base).await;
    assert!(rover.conn > first_conn);
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "accepted at once, not after a timeout: {:?}",
        started.elapsed()
    );
    rover.takes_a_stop().await;
    assert_eq!(rover.link.drops().total(), 0);
}

#[tokio::test]
async fn a_replayed_hello_gets_a_welcome_but_does_not_take_over_the_agents_place() {
    let mut mission = signed_mission(0.5);
    // Short, so the real rover's link counts as silent and a real new Hello would
    // replace it: only the replay is refused.
    mission.monitor.agent_timeout_s = 0.2;
    let mut base = base_station(&mission).await;
    let mut rover = signed_rover(&mut base).await;
    let written = copy(&rover.written);
    let hello_end = written.iter().position(|&b| b == 0).expect("a whole Hello") + 1;
    tokio::time::sleep(Duration::from_millis(300)).await;

    let mut attacker = TcpStream::connect(base.addr).await.unwrap();
    attacker.write_all(&written[..hello_end]).await.unwrap();
    let mut answer = vec![0u8; 256];
    let n = tokio::time::timeout(PATIENCE, attacker.read(&mut answer))
        .await
        .expect("an answer in time")
        .unwrap();
    let mut answer = answer[..n].to_vec();
    let end = answer.iter().position(|&b| b == 0).expect("a whole frame");
    let welcome = protocol::frame::decode::<ToAgent>(&mut answer[..end]).unwrap();
    assert!(
        matches!(welcome.envelope.message, ToAgent::Welcome { .. }),
        "the replay is answered"
    );

    let reason = refusal(&mut base).await;
    assert!(
        reason.contains("no frame signed in the new session"),
        "{reason}"
    );
    // The rover keeps its place: its link was neither closed nor replaced.
    rover.link.write_message(&arrived(5.0)).await.unwrap();
    match next(&mut base.events).await {
        LinkEvent::Message { conn, message, .. } => {
            assert_eq!((conn, message), (rover.conn, arrived(5.0)));
        }
        other => panic!("expected rover1's message on its own link, got {other:?}"),
    }
    rover.takes_a_stop().await;
}

#[tokio::test]
async fn an_unsigned_hello_is_refused_on_a_link_that_requires_signing() {
    let mission = signed_mission(0.5);
    let mut base = base_station(&mission).await;
    let stream = TcpStream::connect(base.addr).await.unwrap();
    let mut rover: AgentEnd<_> = Connection::open(
        stream,
        protocol::name("rover1").unwrap(),
        Framing::Binary,
        None,
    );
    rover.say_hello(&rover1()).await.unwrap();
    let reason = refusal(&mut base).await;
    assert!(reason.contains("Hello refused (unsigned: 1)"), "{reason}");
}

#[tokio::test]
async fn a_hello_on_a_live_signed_radio_reaches_the_executive_with_its_sessions_first_frame() {
    let mission = signed_mission(0.5);
    let (tx, mut rx) = mpsc::channel(16);
    let server = LinkServer::new(&mission, tx, MissionLog::disabled());
    let (agent, base) = tokio::io::duplex(4096);
    tokio::spawn(async move { server.handle(base, "serial radio".into()).await });
    let mut rover = signed_end(agent);
    open_session(&mut rover, arrived(0.0)).await;
    // The executive holds the outbox while the link lives.
    let LinkEvent::Connected {
        outbox: _outbox, ..
    } = next(&mut rx).await
    else {
        panic!("rover1 did not take its place")
    };
    assert!(matches!(next(&mut rx).await, LinkEvent::Message { .. }));
    let first = rover.core().session();

    // The rover restarts behind the radio and says Hello again on the same link.
    rover.say_hello(&rover1()).await.unwrap();
    let welcome = rover.read_message().await.unwrap().expect("a Welcome");
    assert!(matches!(welcome.message, ToAgent::Welcome { .. }));
    assert_ne!(rover.core().session(), first, "a new session");
    let early = rx.try_recv();
    assert!(
        early.is_err(),
        "the Hello waits for the session's first frame: {early:?}"
    );
    rover.write_message(&arrived(1.0)).await.unwrap();
    let LinkEvent::Message { message, .. } = next(&mut rx).await else {
        panic!("the Hello is handed on")
    };
    assert!(matches!(message, ToExecutive::Hello(_)), "{message:?}");
    let LinkEvent::Message { message, .. } = next(&mut rx).await else {
        panic!("then the frame")
    };
    assert_eq!(message, arrived(1.0));
}

#[tokio::test]
async fn a_signed_radio_reopened_under_a_talking_agent_is_taken_up_at_its_next_hello() {
    let mission = signed_mission(2.0);
    let (tx, mut rx) = mpsc::channel(16);
    let server = LinkServer::new(&mission, tx, MissionLog::disabled());
    let resume = resume_for(&mission, "rover1", Framing::Binary).expect("rover1 is in it");
    let radio = |server: &Arc<LinkServer>| {
        let (agent, base) = tokio::io::duplex(4096);
        let (s, r) = (Arc::clone(server), resume.clone());
        tokio::spawn(async move {
            s.handle_resumable(base, "serial radio".into(), Some(&r))
                .await
        });
        agent
    };
    let tap = Tap::new(radio(&server));
    let written = Arc::clone(&tap.written);
    let mut rover = signed_end(tap);
    open_session(&mut rover, arrived(0.0)).await;
    let LinkEvent::Connected { outbox, .. } = next(&mut rx).await else {
        panic!("rover1 did not take its place")
    };
    assert!(matches!(next(&mut rx).await, LinkEvent::Message { .. }));
    let said = written.lock().unwrap_or_else(PoisonError::into_inner).len();
    rover.write_message(&arrived(1.0)).await.unwrap();
    let old_session = copy(&written)[said..].to_vec();
    // Only the rover goes: with the outbox dropped too the server could end the link
    // for that before it reads the frame already on the line.
    drop(rover);
    assert!(matches!(next(&mut rx).await, LinkEvent::Message { .. }));
    assert!(matches!(
        next(&mut rx).await,
        LinkEvent::Disconnected { .. }
    ));
    drop(outbox);

    // The radio is opened again while the rover goes on in its old session: that is
    // not taken up, as the new link has no session; the rover's next Hello is.
    let mut again = signed_end(radio(&server));
    again.write_raw(&old_session).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(
        rx.try_recv().is_err(),
        "an old session's frame takes no place"
    );
    open_session(&mut again, arrived(2.0)).await;
    let LinkEvent::Connected {
        outbox: _outbox, ..
    } = next(&mut rx).await
    else {
        panic!("rover1 not taken up at its Hello")
    };
    let LinkEvent::Message { message, .. } = next(&mut rx).await else {
        panic!("no message after the take-up")
    };
    assert_eq!(message, arrived(2.0));
}

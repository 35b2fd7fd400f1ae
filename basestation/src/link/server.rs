//! The agent link server: TCP listener and serial radios, Hello registration, and one
//! task per live connection that moves messages between the agent and the executive.
//!
//! Registration refuses, with a logged reason, an agent the mission does not name, one
//! of the wrong kind, framing or protocol version, one whose Hello fails the signature
//! check, and a second connection for an agent whose link is alive. A returning agent
//! replaces its silent old link. Nothing queued for an old link is ever sent on the
//! new one: each connection has its own outbox, dropped with it. Refusals are told
//! a few per peer address per 10 s and summed up after (`refusals`, defect 11).
//!
//! On a signed link the Hello is answered with a Welcome, and the agent takes its place
//! in the mission only with its first frame signed in that session (`spec/protocol.md`,
//! "Sessions"): a recorded Hello, replayed, gets its Welcome and nothing more. A Hello
//! on a live signed link (a radio whose agent restarted) is answered the same way and
//! handed to the executive only once the new session has carried a frame.

use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use protocol::{DropStats, Framing, Hello, PROTOCOL_VERSION, Received, ToAgent, ToExecutive};
use serde::Serialize;
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

use super::connection::{Connection, LinkError};
use super::handshake::{Greeting, HandshakeError, Resume, read_greeting_or_resume};
use crate::ids::AgentId;
use crate::mission::{Mission, TransportKind};
use crate::mission_log::MissionLog;
use crate::planner::scenario;

/// Messages queued per connection before further ones are dropped and counted (a slow
/// radio must never block the executive).
pub const OUTBOX_LEN: usize = 256;
/// The executive's sender id on the link.
pub const EXECUTIVE_ID: &str = "basestation";

/// What the link server tells the executive.
// Updates arrive at 30 Hz per agent; boxing every message would cost an allocation each.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum LinkEvent {
    /// An agent said Hello and was registered.
    Connected {
        /// The agent its Hello named, as the mission lists it.
        agent: AgentId,
        /// Connection number, unique for the server's life.
        conn: u64,
        /// Where it connected from.
        peer: String,
        /// Messages to the agent over this connection.
        outbox: mpsc::Sender<ToAgent>,
    },
    /// A message from a registered agent.
    Message {
        /// The registered agent it came from.
        agent: AgentId,
        /// The connection it came over (see `Connected`).
        conn: u64,
        /// The message as decoded from the frame.
        message: ToExecutive,
        /// When it was decoded.
        at: Instant,
    },
    /// A registered agent's connection ended.
    Disconnected {
        /// The agent whose connection ended.
        agent: AgentId,
        /// The connection that ended (see `Connected`).
        conn: u64,
        /// Why it ended, as the log and the terminal show it.
        reason: String,
    },
    /// A connection was refused at registration.
    Refused {
        /// Where it came from.
        peer: String,
        /// Why, for the operator.
        reason: String,
    },
}

/// A refused link, as logged.
#[derive(Debug, Serialize)]
struct Refusal<'a> {
    kind: &'static str,
    peer: &'a str,
    reason: &'a str,
}

/// Why a link was refused before its agent took a place in the mission.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Refused {
    /// Its first frame named no agent.
    #[error("{0}")]
    Handshake(#[from] HandshakeError),
    /// The mission does not name the agent.
    #[error("unknown agent \"{0}\": not in this mission")]
    UnknownAgent(String),
    /// The agent is a rover in the mission and says astronaut, or the other way round.
    #[error("agent \"{agent}\" announced the wrong kind ({kind:?})")]
    WrongKind {
        /// The agent the Hello named.
        agent: String,
        /// The kind its Hello says.
        kind: protocol::AgentKind,
    },
    /// The agent speaks another protocol version.
    #[error(
        "agent \"{agent}\" speaks protocol version {theirs}, this base station {PROTOCOL_VERSION}"
    )]
    WrongVersion {
        /// The agent the Hello named.
        agent: String,
        /// The version its Hello says.
        theirs: u8,
    },
    /// The agent uses the other framing than the mission gives it.
    #[error("agent \"{agent}\" uses {theirs:?} framing, the mission says {mission:?}")]
    WrongFraming {
        /// The agent the Hello named.
        agent: String,
        /// The framing it speaks.
        theirs: Framing,
        /// The framing the mission configures.
        mission: Framing,
    },
    /// The Hello did not pass the link's checks (signature, signing required).
    #[error("agent \"{agent}\": Hello refused ({drops})")]
    HelloRefused {
        /// The agent the Hello named.
        agent: String,
        /// What was dropped.
        drops: DropStats,
    },
    /// A signed Hello was answered, but no frame signed in the new session followed:
    /// a replayed Hello looks like this.
    #[error(
        "agent \"{agent}\": no frame signed in the new session within {:.1} s (dropped: {drops})",
        .waited.as_secs_f64()
    )]
    NoSessionFrame {
        /// The agent the Hello named.
        agent: String,
        /// How long the server waited.
        waited: Duration,
        /// What was dropped meanwhile.
        drops: DropStats,
    },
    /// The link failed or closed before the agent's first frame in its session.
    #[error("agent \"{agent}\": link ended before its first frame in the session: {reason}")]
    EndedEarly {
        /// The agent the Hello named.
        agent: String,
        /// What ended it.
        reason: String,
    },
    /// The agent's link is alive: a second one is not taken.
    #[error("duplicate agent \"{0}\": its link is alive")]
    Duplicate(String),
}

/// An agent's live link in the registry.
struct LiveLink {
    conn: u64,
    last_rx: Arc<AtomicU64>,
    closer: watch::Sender<bool>,
}

struct AgentEntry {
    kind: scenario::AgentKind,
    framing: Framing,
    key: Option<protocol::Key>,
    live: Option<LiveLink>,
}

/// A link that has taken its agent's place.
struct Registration {
    conn: u64,
    /// When the agent was last heard, ms since the server started.
    last_rx: Arc<AtomicU64>,
    /// Turns true when a newer link replaces this one.
    closed: watch::Receiver<bool>,
}

/// The mission's roster as the link server sees it.
pub struct LinkServer {
    agents: Mutex<HashMap<String, AgentEntry>>,
    started: Instant,
    next_conn: AtomicU64,
    hello_timeout: Duration,
    agent_timeout: Duration,
    events: mpsc::Sender<LinkEvent>,
    log: MissionLog,
    /// How many refusals per peer address are told (defect 11).
    refusals: Arc<refusals::RefusalGate>,
    /// Turns true when the mission is over: every link and radio loop ends.
    stop: watch::Sender<bool>,
}

type ExecutiveEnd<S> = Connection<S, ToAgent, ToExecutive>;

impl LinkServer {
    /// A server for `mission` that reports to `events`.
    pub fn new(mission: &Mission, events: mpsc::Sender<LinkEvent>, log: MissionLog) -> Arc<Self> {
        let mut agents = HashMap::new();
        for link in &mission.agents {
            let kind = mission
                .scenario
                .agents
                .iter()
                .find(|a| a.id == link.id)
                .map_or(scenario::AgentKind::Rover, |a| a.kind);
            agents.insert(
                link.id.clone(),
                AgentEntry {
                    kind,
                    framing: link.framing,
                    key: link.key.clone(),
                    live: None,
                },
            );
        }
        Arc::new(Self {
            agents: Mutex::new(agents),
            started: Instant::now(),
            next_conn: AtomicU64::new(1),
            hello_timeout: Duration::from_secs_f64(mission.monitor.hello_timeout_s),
            agent_timeout: Duration::from_secs_f64(mission.monitor.agent_timeout_s),
            refusals: refusals::RefusalGate::new(log.clone(), events.clone()),
            events,
            log,
            stop: watch::channel(false).0,
        })
    }

    /// Ends every link and serial radio loop, and waits (at most `wait`) until they
    /// have let go of the server, so the mission log is no longer written to.
    pub async fn shutdown(self: Arc<Self>, wait: Duration) {
        self.stop.send_replace(true);
        let deadline = Instant::now() + wait;
        // The refusal summary task holds the log too, and tells what is left at stop.
        let busy = |s: &Arc<Self>| Arc::strong_count(s) > 1 || Arc::strong_count(&s.refusals) > 1;
        while busy(&self) && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Accepts TCP agents on `listener` until `shutdown` completes.
    pub async fn serve_tcp(
        self: Arc<Self>,
        listener: TcpListener,
        shutdown: impl Future<Output = ()>,
    ) {
        tokio::pin!(shutdown);
        loop {
            tokio::select! {
                () = &mut shutdown => return,
                accepted = listener.accept() => match accepted {
                    Ok((socket, peer)) => {
                        let _ = socket.set_nodelay(true);
                        let server = Arc::clone(&self);
                        tokio::spawn(async move { server.handle(socket, peer.to_string()).await });
                    }
                    Err(e) => {
                        tracing::warn!("accept failed: {e}");
                        tokio::time::sleep(Duration::from_millis(100)).await;
                    }
                },
            }
        }
    }

    /// Opens every serial agent's radio and keeps it open (re-opening after errors).
    pub fn spawn_serial(self: &Arc<Self>, mission: &Mission) {
        for link in mission
            .agents
            .iter()
            .filter(|a| a.transport == TransportKind::Serial)
        {
            let (Some(device), baud) = (link.device.clone(), link.baud) else {
                continue;
            };
            let server = Arc::clone(self);
            let mut stop = self.stop.subscribe();
            let resume = resume_for(mission, &link.id, link.framing);
            tokio::spawn(async move {
                let shown = device.display().to_string();
                while !*stop.borrow_and_update() {
                    let port =
                        tokio_serial::SerialStream::open(&tokio_serial::new(shown.clone(), baud));
                    match port {
                        Ok(port) => {
                            server
                                .handle_resumable(port, format!("serial {shown}"), resume.as_ref())
                                .await
                        }
                        Err(e) => tracing::warn!(
                            "cannot open serial radio {shown}: {e} - check the device path and that the user is in the dialout group"
                        ),
                    }
                    tokio::select! {
                        _ = stop.changed() => {}
                        () = tokio::time::sleep(Duration::from_secs(1)) => {}
                    }
                }
            });
        }
    }

    /// Runs one link from its first byte to its end.
    pub async fn handle<S: AsyncRead + AsyncWrite + Unpin>(&self, stream: S, peer: String) {
        self.handle_resumable(stream, peer, None).await
    }

    /// As [`LinkServer::handle`]; with `resume` (a serial radio, which belongs to one
    /// agent), a link that starts mid-stream is taken up without a new Hello. On a
    /// signed link that needs a new session all the same, which the agent opens with
    /// its next Hello (it says one after its link timeout).
    pub async fn handle_resumable<S: AsyncRead + AsyncWrite + Unpin>(
        &self,
        mut stream: S,
        peer: String,
        resume: Option<&Resume>,
    ) {
        let greeting = match read_greeting_or_resume(&mut stream, self.hello_timeout, resume).await
        {
            Ok(g) => g,
            Err(e) => return self.refuse(&peer, &e.into()).await,
        };
        let key = match self.admit(&greeting) {
            Ok(key) => key,
            Err(reason) => return self.refuse(&peer, &reason).await,
        };
        let Some(me) = protocol::name(EXECUTIVE_ID) else {
            return;
        };
        let mut link: ExecutiveEnd<S> = Connection::open(stream, me, greeting.framing, key);
        link.feed(&greeting.bytes);
        let agent = greeting.hello.name.to_string();
        let opened = match self.open_session(&mut link, &greeting).await {
            Ok(o) => o,
            Err(reason) => return self.refuse(&peer, &reason).await,
        };
        let Registration {
            conn,
            last_rx,
            mut closed,
        } = match self.register(&agent) {
            Ok(r) => r,
            Err(reason) => return self.refuse(&peer, &reason).await,
        };
        let (outbox, mut rx) = mpsc::channel(OUTBOX_LEN);
        tracing::info!(
            "{agent} connected from {peer} ({:?} framing{})",
            greeting.framing,
            if link.core().is_signed() {
                ", signed"
            } else {
                ""
            }
        );
        self.log
            .link_in(&agent, &ToExecutive::Hello(opened.hello.clone()));
        let _ = self
            .events
            .send(LinkEvent::Connected {
                agent: AgentId::from(&agent),
                conn,
                peer: peer.clone(),
                outbox,
            })
            .await;
        let mut stop = self.stop.subscribe();
        let mut held_hello = None;
        let mut reason = String::new();
        if let Some(first) = opened.first {
            reason = self.deliver(&agent, conn, &last_rx, first.message).await;
        }
        while reason.is_empty() {
            tokio::select! {
                got = link.read_message() => match got {
                    Ok(Some(m)) => {
                        reason = self.on_message(&mut link, &agent, conn, &last_rx, &mut held_hello, m).await;
                    }
                    Ok(None) => reason = "closed by the agent".into(),
                    Err(e) => reason = e.to_string(),
                },
                out = rx.recv() => match out {
                    Some(m) => {
                        self.log.link_out(&agent, &m);
                        if let Err(e) = link.write_message(&m).await {
                            reason = e.to_string();
                        }
                    }
                    None => reason = "dropped by the executive".into(),
                },
                _ = closed.changed() => reason = "replaced by a newer link".into(),
                _ = stop.changed() => reason = "mission over".into(),
            }
        }
        let drops = link.drops();
        if drops.total() > 0 {
            tracing::warn!("{agent}: dropped frames: {drops}");
        }
        self.unregister(&agent, conn);
        tracing::info!("{agent} disconnected: {reason}");
        let _ = self
            .events
            .send(LinkEvent::Disconnected {
                agent: agent.into(),
                conn,
                reason,
            })
            .await;
    }

    /// One message on a registered link. A Hello on a signed link is answered with a
    /// Welcome and held until its session carries a frame; the executive hears of it
    /// then. Returns why the link ends, or an empty string.
    async fn on_message<S: AsyncRead + AsyncWrite + Unpin>(
        &self,
        link: &mut ExecutiveEnd<S>,
        agent: &str,
        conn: u64,
        last_rx: &AtomicU64,
        held_hello: &mut Option<(Hello, u32)>,
        m: Received<ToExecutive>,
    ) -> String {
        if let ToExecutive::Hello(hello) = &m.message
            && link.core().is_signed()
        {
            if let Err(e) = self.answer(link, agent).await {
                return e.to_string();
            }
            *held_hello = Some((hello.clone(), link.core().sessions_opened()));
            return String::new();
        }
        let opened = link.core().sessions_opened();
        if let Some((hello, _)) = held_hello.take_if(|(_, before)| opened > *before) {
            // The restarted agent's first frame in its new session: now it counts.
            let reason = self
                .deliver(agent, conn, last_rx, ToExecutive::Hello(hello))
                .await;
            if !reason.is_empty() {
                return reason;
            }
        }
        self.deliver(agent, conn, last_rx, m.message).await
    }

    /// Hands one accepted message to the executive.
    async fn deliver(
        &self,
        agent: &str,
        conn: u64,
        last_rx: &AtomicU64,
        message: ToExecutive,
    ) -> String {
        last_rx.store(self.now_ms(), Ordering::Relaxed);
        self.log.link_in(agent, &message);
        let event = LinkEvent::Message {
            agent: agent.into(),
            conn,
            message,
            at: Instant::now(),
        };
        if self.events.send(event).await.is_err() {
            return "executive stopped".into();
        }
        String::new()
    }

    /// Sends the Welcome that answers the Hello just received.
    async fn answer<S: AsyncRead + AsyncWrite + Unpin>(
        &self,
        link: &mut ExecutiveEnd<S>,
        agent: &str,
    ) -> Result<(), LinkError> {
        link.welcome().await?;
        tracing::debug!("{agent}: Hello answered with a Welcome");
        Ok(())
    }

    /// Decodes the greeting again with the agent's key and, on a signed link, runs the
    /// Welcome exchange until the agent's first frame signed in the new session.
    async fn open_session<S: AsyncRead + AsyncWrite + Unpin>(
        &self,
        link: &mut ExecutiveEnd<S>,
        greeting: &Greeting,
    ) -> Result<Opened, Refused> {
        let agent = greeting.hello.name.to_string();
        let ended = |e: LinkError| Refused::EndedEarly {
            agent: agent.clone(),
            reason: e.to_string(),
        };
        let first = link.next_buffered().map_err(ended)?;
        let hello_refused = || Refused::HelloRefused {
            agent: agent.clone(),
            drops: link.drops(),
        };
        if !link.core().is_signed() {
            // Unsigned: the first frame is the Hello, or the message a radio was taken
            // up at, which goes on to the executive.
            let first = first.ok_or_else(hello_refused)?;
            let first = (!greeting.said_hello).then_some(first);
            return Ok(Opened {
                hello: greeting.hello.clone(),
                first,
            });
        }
        let mut hello = greeting.hello.clone();
        match first {
            Some(Received {
                message: ToExecutive::Hello(h),
                ..
            }) => {
                self.answer(link, &agent).await.map_err(ended)?;
                hello = h;
            }
            // A signed Hello that did not verify, or an unsigned one: refused at once.
            _ if greeting.said_hello => return Err(hello_refused()),
            _ => {}
        }
        let waited = self.hello_timeout;
        let exchange = async {
            loop {
                match link.read_message().await.map_err(ended)? {
                    Some(Received {
                        message: ToExecutive::Hello(h),
                        ..
                    }) => {
                        self.answer(link, &agent).await.map_err(ended)?;
                        hello = h;
                    }
                    Some(m) => {
                        return Ok(Opened {
                            hello: hello.clone(),
                            first: Some(m),
                        });
                    }
                    None => {
                        return Err(Refused::EndedEarly {
                            agent: agent.clone(),
                            reason: "closed by the agent".into(),
                        });
                    }
                }
            }
        };
        match tokio::time::timeout(waited, exchange).await {
            Ok(r) => r,
            Err(_) => Err(Refused::NoSessionFrame {
                agent: agent.clone(),
                waited,
                drops: link.drops(),
            }),
        }
    }

    fn now_ms(&self) -> u64 {
        u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    /// Checks a greeting against the mission's roster; gives the agent's key.
    fn admit(&self, g: &Greeting) -> Result<Option<protocol::Key>, Refused> {
        let agent = g.hello.name.to_string();
        let agents = self.agents.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(entry) = agents.get(&agent) else {
            return Err(Refused::UnknownAgent(agent));
        };
        let kind_ok = matches!(
            (entry.kind, g.hello.kind),
            (scenario::AgentKind::Rover, protocol::AgentKind::Rover)
                | (
                    scenario::AgentKind::Astronaut,
                    protocol::AgentKind::Astronaut
                )
        );
        if !kind_ok {
            return Err(Refused::WrongKind {
                agent,
                kind: g.hello.kind,
            });
        }
        if g.hello.protocol_version != PROTOCOL_VERSION {
            return Err(Refused::WrongVersion {
                agent,
                theirs: g.hello.protocol_version,
            });
        }
        if entry.framing != g.framing {
            return Err(Refused::WrongFraming {
                agent,
                theirs: g.framing,
                mission: entry.framing,
            });
        }
        Ok(entry.key.clone())
    }

    /// Gives `agent` its place in the mission on this link, replacing a silent one.
    fn register(&self, agent: &str) -> Result<Registration, Refused> {
        let mut agents = self.agents.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(entry) = agents.get_mut(agent) else {
            return Err(Refused::UnknownAgent(agent.into()));
        };
        if let Some(live) = &entry.live {
            let silent_ms = self
                .now_ms()
                .saturating_sub(live.last_rx.load(Ordering::Relaxed));
            if Duration::from_millis(silent_ms) < self.agent_timeout {
                return Err(Refused::Duplicate(agent.into()));
            }
            let _ = live.closer.send(true);
        }
        let conn = self.next_conn.fetch_add(1, Ordering::Relaxed);
        let last_rx = Arc::new(AtomicU64::new(self.now_ms()));
        let (closer, closed) = watch::channel(false);
        entry.live = Some(LiveLink {
            conn,
            last_rx: Arc::clone(&last_rx),
            closer,
        });
        Ok(Registration {
            conn,
            last_rx,
            closed,
        })
    }

    fn unregister(&self, agent: &str, conn: u64) {
        let mut agents = self.agents.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(entry) = agents.get_mut(agent)
            && entry.live.as_ref().is_some_and(|l| l.conn == conn)
        {
            entry.live = None;
        }
    }

    async fn refuse(&self, peer: &str, reason: &Refused) {
        let reason = reason.to_string();
        let verdict = self
            .refusals
            .admit(peer, &reason, self.stop.subscribe())
            .await;
        if verdict == refusals::Verdict::Quiet {
            return;
        }
        tracing::warn!("refused link from {peer}: {reason}");
        self.log.record(
            "/executive/event",
            &Refusal {
                kind: "link_refused",
                peer,
                reason: &reason,
            },
        );
        let _ = self
            .events
            .send(LinkEvent::Refused {
                peer: peer.into(),
                reason,
            })
            .await;
    }
}

/// What a link's opening exchange gives: the agent's Hello, and the first message to
/// hand on (the first frame of a signed session, or the message a radio was taken up
/// at).
struct Opened {
    hello: Hello,
    first: Option<Received<ToExecutive>>,
}

/// The Hello a serial radio's agent said when the mission began, from the mission
/// file: what a radio re-opened mid-stream is taken up with.
fn resume_for(mission: &Mission, id: &str, framing: Framing) -> Option<Resume> {
    let spec = mission.scenario.agents.iter().find(|a| a.id == id)?;
    let mut competences = heapless::Vec::new();
    for c in &spec.competences {
        if let Some(n) = protocol::name(c) {
            let _ = competences.push(n);
        }
    }
    Some(Resume {
        hello: protocol::Hello {
            name: protocol::name(id)?,
            kind: match spec.kind {
                scenario::AgentKind::Rover => protocol::AgentKind::Rover,
                scenario::AgentKind::Astronaut => protocol::AgentKind::Astronaut,
            },
            competences,
            protocol_version: PROTOCOL_VERSION,
            nonce: None,
        },
        framing,
    })
}

mod refusals;
#[cfg(test)]
mod tests;

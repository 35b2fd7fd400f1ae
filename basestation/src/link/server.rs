//! The agent link server: TCP listener and serial radios, Hello registration, and one
//! task per live connection that moves messages between the agent and the executive.
//!
//! Registration refuses, with a logged reason, an agent the mission does not name, one
//! of the wrong kind, framing or protocol version, one whose Hello fails the signature
//! check, and a second connection for an agent whose link is alive. A returning agent
//! replaces its silent old link. Nothing queued for an old link is ever sent on the
//! new one: each connection has its own outbox, dropped with it.

use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use protocol::{Framing, Signer, ToAgent, ToExecutive, Verifier};
use serde::Serialize;
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

use super::connection::{Connection, SharedVerifier};
use super::handshake::{Greeting, Resume, read_greeting_or_resume, verify_hello};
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
        /// Agent id.
        agent: String,
        /// Connection number, unique for the server's life.
        conn: u64,
        /// Where it connected from.
        peer: String,
        /// Messages to the agent over this connection.
        outbox: mpsc::Sender<ToAgent>,
    },
    /// A message from a registered agent.
    Message {
        /// Agent id.
        agent: String,
        /// Connection number.
        conn: u64,
        /// The message.
        message: ToExecutive,
        /// When it was decoded.
        at: Instant,
    },
    /// A registered agent's connection ended.
    Disconnected {
        /// Agent id.
        agent: String,
        /// Connection number.
        conn: u64,
        /// Why.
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

struct AgentEntry {
    kind: scenario::AgentKind,
    framing: Framing,
    key: Option<protocol::Key>,
    verifier: Option<SharedVerifier>,
    live: Option<(u64, Arc<AtomicU64>, watch::Sender<bool>)>,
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
    /// Turns true when the mission is over: every link and radio loop ends.
    stop: watch::Sender<bool>,
}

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
                    framing: link.framing.into(),
                    key: link.key.clone(),
                    verifier: link
                        .key
                        .clone()
                        .map(|k| Arc::new(Mutex::new(Verifier::new(k, true)))),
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
        while Arc::strong_count(&self) > 1 && Instant::now() < deadline {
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
            let resume = resume_for(mission, &link.id, link.framing.into());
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
    /// agent), a link that starts mid-stream is taken up without a new Hello.
    pub async fn handle_resumable<S: AsyncRead + AsyncWrite + Unpin>(
        &self,
        mut stream: S,
        peer: String,
        resume: Option<&Resume>,
    ) {
        let greeting = match read_greeting_or_resume(&mut stream, self.hello_timeout, resume).await
        {
            Ok(g) => g,
            Err(reason) => return self.refuse(&peer, &reason).await,
        };
        let (conn, last_rx, mut closed, key, verifier) = match self.register(&greeting) {
            Ok(r) => r,
            Err(reason) => return self.refuse(&peer, &reason).await,
        };
        let agent = greeting.hello.name.as_str().to_string();
        let Some(me) = protocol::name(EXECUTIVE_ID) else {
            return;
        };
        let signer = key.map(Signer::new);
        let mut link: Connection<S, ToAgent, ToExecutive> =
            Connection::new(stream, me, greeting.framing, signer, verifier);
        let (outbox, mut rx) = mpsc::channel(OUTBOX_LEN);
        tracing::info!(
            "{agent} connected from {peer} ({:?} framing)",
            greeting.framing
        );
        self.log
            .link_in(&agent, &ToExecutive::Hello(greeting.hello.clone()));
        let _ = self
            .events
            .send(LinkEvent::Connected {
                agent: agent.clone(),
                conn,
                peer: peer.clone(),
                outbox,
            })
            .await;
        let mut stop = self.stop.subscribe();
        let mut reason = match link.feed(&greeting.rest) {
            Ok(()) => String::new(),
            Err(e) => e.to_string(),
        };
        while reason.is_empty() {
            tokio::select! {
                got = link.read_message() => match got {
                    Ok(Some(m)) => {
                        last_rx.store(self.now_ms(), Ordering::Relaxed);
                        self.log.link_in(&agent, &m.message);
                        let event = LinkEvent::Message { agent: agent.clone(), conn, message: m.message, at: Instant::now() };
                        if self.events.send(event).await.is_err() {
                            reason = "executive stopped".into();
                        }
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
                agent,
                conn,
                reason,
            })
            .await;
    }

    fn now_ms(&self) -> u64 {
        u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    #[allow(clippy::type_complexity)]
    fn register(
        &self,
        g: &Greeting,
    ) -> Result<
        (
            u64,
            Arc<AtomicU64>,
            watch::Receiver<bool>,
            Option<protocol::Key>,
            Option<SharedVerifier>,
        ),
        String,
    > {
        let id = g.hello.name.as_str();
        let mut agents = self.agents.lock().unwrap_or_else(PoisonError::into_inner);
        let Some(entry) = agents.get_mut(id) else {
            return Err(format!("unknown agent \"{id}\": not in this mission"));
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
            return Err(format!(
                "agent \"{id}\" announced the wrong kind ({:?})",
                g.hello.kind
            ));
        }
        if g.hello.protocol_version != protocol::PROTOCOL_VERSION {
            return Err(format!(
                "agent \"{id}\" speaks protocol version {}, this base station {}",
                g.hello.protocol_version,
                protocol::PROTOCOL_VERSION
            ));
        }
        if entry.framing != g.framing {
            return Err(format!(
                "agent \"{id}\" uses {:?} framing, the mission says {:?}",
                g.framing, entry.framing
            ));
        }
        if let (Some(v), Some(frame)) = (&entry.verifier, &g.frame) {
            verify_hello(frame, v).map_err(|r| format!("agent \"{id}\": Hello refused ({r})"))?;
        }
        if let Some((_, last_rx, closer)) = &entry.live {
            let silent_ms = self
                .now_ms()
                .saturating_sub(last_rx.load(Ordering::Relaxed));
            if Duration::from_millis(silent_ms) < self.agent_timeout {
                return Err(format!("duplicate agent \"{id}\": its link is alive"));
            }
            let _ = closer.send(true);
        }
        let conn = self.next_conn.fetch_add(1, Ordering::Relaxed);
        let last_rx = Arc::new(AtomicU64::new(self.now_ms()));
        let (closer, closed) = watch::channel(false);
        entry.live = Some((conn, Arc::clone(&last_rx), closer));
        Ok((
            conn,
            last_rx,
            closed,
            entry.key.clone(),
            entry.verifier.clone(),
        ))
    }

    fn unregister(&self, agent: &str, conn: u64) {
        let mut agents = self.agents.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(entry) = agents.get_mut(agent)
            && entry.live.as_ref().is_some_and(|(c, _, _)| *c == conn)
        {
            entry.live = None;
        }
    }

    async fn refuse(&self, peer: &str, reason: &str) {
        tracing::warn!("refused link from {peer}: {reason}");
        self.log.record(
            "/executive/event",
            &Refusal {
                kind: "link_refused",
                peer,
                reason,
            },
        );
        let _ = self
            .events
            .send(LinkEvent::Refused {
                peer: peer.into(),
                reason: reason.into(),
            })
            .await;
    }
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
            protocol_version: protocol::PROTOCOL_VERSION,
        },
        framing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Connection;
    use protocol::{AgentKind, Hello};

    fn hello(id: &str, kind: AgentKind) -> ToExecutive {
        ToExecutive::Hello(Hello {
            name: protocol::name(id).unwrap(),
            kind,
            competences: Default::default(),
            protocol_version: protocol::PROTOCOL_VERSION,
        })
    }

    /// Starts a link over an in-memory byte stream (what a serial radio is to the
    /// server) and says `first` on it.
    async fn link(
        server: &Arc<LinkServer>,
        id: &str,
        first: ToExecutive,
    ) -> Connection<tokio::io::DuplexStream, ToExecutive, ToAgent> {
        let (agent, base) = tokio::io::duplex(4096);
        let s = Arc::clone(server);
        tokio::spawn(async move { s.handle(base, "radio".into()).await });
        let mut c = Connection::new(
            agent,
            protocol::name(id).unwrap(),
            Framing::Binary,
            None,
            None,
        );
        c.write_message(&first).await.unwrap();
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
        let mut next = async || {
            tokio::time::timeout(Duration::from_secs(5), rx.recv())
                .await
                .unwrap()
                .unwrap()
        };

        let mut rover = link(&server, "rover1", hello("rover1", AgentKind::Rover)).await;
        let LinkEvent::Connected { agent, outbox, .. } = next().await else {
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
            let _c = link(&server, id, hello(id, kind)).await;
            match next().await {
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
        let mut c: Connection<_, ToExecutive, ToAgent> = Connection::new(
            agent,
            protocol::name("rover1").unwrap(),
            Framing::Binary,
            None,
            None,
        );
        // The agent goes on with what it was doing: updates, no Hello.
        let arrived = |x| ToExecutive::Arrived { x, y: 0.0 };
        c.write_message(&arrived(1.0)).await.unwrap();
        c.write_message(&arrived(2.0)).await.unwrap();
        let mut next = async || {
            tokio::time::timeout(Duration::from_secs(5), rx.recv())
                .await
                .unwrap()
                .unwrap()
        };
        let LinkEvent::Connected { agent, outbox, .. } = next().await else {
            panic!("rover1 not taken up")
        };
        assert_eq!(agent, "rover1");
        let LinkEvent::Message { message, .. } = next().await else {
            panic!("no message after the take-up")
        };
        assert_eq!(message, arrived(2.0));
        outbox.send(ToAgent::Stop).await.unwrap();
        assert_eq!(
            c.read_message().await.unwrap().unwrap().message,
            ToAgent::Stop
        );
    }
}

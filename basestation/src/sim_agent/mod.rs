//! Simulated agents (thesis 4.1.1-4.1.2) that speak the same protocol over the same
//! transports as real agents, so one can replace a real rover or astronaut exactly:
//! `basestation sim-agent --mission FILE --agent ID`.
//!
//! [`SimAgent`] is the behaviour as a plain `step(dt, inbox)` struct; [`run`] is the
//! thin task that connects it (TCP, or the far end of a serial link), says Hello
//! through protocol's link core (on a signed link: a fresh nonce, then the Welcome
//! that opens the session), steps it at the update rate and reconnects when the link
//! drops. A signed agent that hears nothing valid for its link timeout says Hello
//! again, as a rover on a radio does (`spec/protocol.md`, "Sessions").

mod model;
mod picture;
pub mod pty;

use std::time::{Duration, Instant};

use protocol::{ToAgent, ToExecutive};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::net::TcpStream;

use crate::link::{Connection, LinkError};
use crate::mission::{Mission, TransportKind};

pub use model::SimAgent;

/// Why a simulated agent stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The mission does not name this agent.
    #[error("agent \"{0}\" is not in the mission - pick one of its scenario's agents")]
    UnknownAgent(String),
    /// The agent's name does not fit the link's name field.
    #[error("agent id \"{0}\" is too long for the link (at most 24 bytes)")]
    BadName(String),
    /// A serial agent has no `agent_device` to open.
    #[error("agent \"{0}\" uses a serial link but the mission gives no agent_device for it")]
    NoDevice(String),
    /// The link given to [`run_on`] failed.
    #[error("link failed: {0}")]
    Link(#[from] LinkError),
}

/// How the simulated agent ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimExit {
    /// A scripted `die` event: it went silent on purpose.
    Died,
    /// The stop future completed.
    Stopped,
}

/// What a runner needs before its first byte: the agent's model and link settings.
struct Prepared {
    agent: SimAgent,
    link: crate::mission::AgentLink,
    me: protocol::Name,
    timing: Timing,
}

/// The wall-clock pace of one simulated agent.
#[derive(Debug, Clone, Copy)]
struct Timing {
    /// Mission seconds per wall second.
    speedup: f64,
    /// Between updates.
    period: Duration,
    /// Silence after which a signed agent says Hello again.
    link_timeout: Duration,
}

fn prepare(mission: &Mission, id: &str) -> Result<Prepared, SimError> {
    let spec = mission
        .scenario
        .agents
        .iter()
        .find(|a| a.id == id)
        .cloned()
        .ok_or_else(|| SimError::UnknownAgent(id.into()))?;
    let link = mission
        .agent(id)
        .cloned()
        .ok_or_else(|| SimError::UnknownAgent(id.into()))?;
    let me = protocol::name(id).ok_or_else(|| SimError::BadName(id.into()))?;
    Ok(Prepared {
        agent: SimAgent::new(spec, mission.scenario.tasks.clone(), mission.sim.clone()),
        link,
        me,
        timing: Timing {
            speedup: mission.speedup,
            period: Duration::from_secs_f64(1.0 / mission.sim.update_hz),
            link_timeout: Duration::from_secs_f64(mission.monitor.link_timeout_s),
        },
    })
}

/// Runs agent `id` of `mission` until `stop` completes or a scripted death; connects to
/// `addr` (TCP agents) and reconnects after every drop.
pub async fn run(
    mission: &Mission,
    id: &str,
    addr: std::net::SocketAddr,
    stop: impl std::future::Future<Output = ()>,
) -> Result<SimExit, SimError> {
    let Prepared {
        mut agent,
        link,
        me,
        timing,
    } = prepare(mission, id)?;
    tokio::pin!(stop);
    loop {
        let attempt = async {
            let Some(stream) = open_stream(&link, id, addr).await? else {
                return Ok(None);
            };
            let ended = session(&mut agent, stream, me.clone(), &link, timing).await;
            Ok::<_, SimError>(Some(ended))
        };
        let outcome = tokio::select! {
            () = &mut stop => return Ok(SimExit::Stopped),
            r = attempt => r?,
        };
        if agent.is_dead() {
            return Ok(SimExit::Died);
        }
        if let Some(Err(e)) = outcome {
            tracing::info!("{id}: link ended: {e} - reconnecting");
        }
        tokio::select! {
            () = &mut stop => return Ok(SimExit::Stopped),
            () = tokio::time::sleep(Duration::from_millis(200)) => {}
        }
    }
}

/// A byte stream of either transport, so one session serves both.
trait LinkStream: AsyncRead + AsyncWrite + Unpin + Send {}

impl<T: AsyncRead + AsyncWrite + Unpin + Send> LinkStream for T {}

/// Opens the agent's side of its link: a TCP connection to `addr`, or its serial
/// device. `Ok(None)` when it cannot be opened now (the caller retries).
async fn open_stream(
    link: &crate::mission::AgentLink,
    id: &str,
    addr: std::net::SocketAddr,
) -> Result<Option<Box<dyn LinkStream>>, SimError> {
    match link.transport {
        TransportKind::Tcp => Ok(TcpStream::connect(addr).await.ok().map(|s| {
            let _ = s.set_nodelay(true);
            Box::new(s) as Box<dyn LinkStream>
        })),
        TransportKind::Serial => {
            let Some(dev) = &link.agent_device else {
                return Err(SimError::NoDevice(id.into()));
            };
            let builder = tokio_serial::new(dev.display().to_string(), link.baud);
            match tokio_serial::SerialStream::open(&builder) {
                Ok(s) => Ok(Some(Box::new(s))),
                Err(e) => {
                    tracing::warn!("{id}: cannot open {}: {e}", dev.display());
                    Ok(None)
                }
            }
        }
    }
}

/// Runs agent `id` of `mission` over one byte stream the caller has already opened
/// (for example the master side of a pty pair standing in for a radio) until the link
/// ends, `stop` completes or a scripted death. Unlike [`run`] it does not reconnect;
/// a link that fails is [`SimError::Link`], one the peer closes is [`SimExit::Stopped`].
pub async fn run_on<S: AsyncRead + AsyncWrite + Unpin>(
    mission: &Mission,
    id: &str,
    stream: S,
    stop: impl std::future::Future<Output = ()>,
) -> Result<SimExit, SimError> {
    let Prepared {
        mut agent,
        link,
        me,
        timing,
    } = prepare(mission, id)?;
    let ended = tokio::select! {
        () = stop => None,
        r = session(&mut agent, stream, me, &link, timing) => Some(r),
    };
    if let Some(r) = ended {
        r?;
    }
    Ok(if agent.is_dead() {
        SimExit::Died
    } else {
        SimExit::Stopped
    })
}

type AgentEnd<S> = Connection<S, ToExecutive, ToAgent>;

/// One connected session: Hello (and on a signed link the Welcome), then updates at
/// the update rate and the agent's own messages as they happen. Ends when the link
/// fails or the agent dies.
async fn session<S: AsyncRead + AsyncWrite + Unpin>(
    agent: &mut SimAgent,
    stream: S,
    me: protocol::Name,
    link: &crate::mission::AgentLink,
    timing: Timing,
) -> Result<(), LinkError> {
    let mut conn: AgentEnd<S> = Connection::open(stream, me, link.framing, link.key.clone());
    if !say_hello(&mut conn, agent, timing.link_timeout).await? {
        return Ok(());
    }
    let mut tick = tokio::time::interval(timing.period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last = Instant::now();
    let mut heard = Instant::now();
    let mut inbox: Vec<ToAgent> = Vec::new();
    loop {
        tokio::select! {
            got = conn.read_message() => match got? {
                Some(m) => {
                    heard = Instant::now();
                    let urgent = matches!(m.message, ToAgent::Goto { .. } | ToAgent::Execute { .. } | ToAgent::Stop);
                    inbox.push(m.message);
                    if !urgent {
                        continue;
                    }
                }
                None => return Ok(()),
            },
            _ = tick.tick() => {}
        }
        if conn.core().is_signed() && heard.elapsed() > timing.link_timeout {
            tracing::info!(
                "{}: nothing valid heard for {:?} - saying Hello again",
                agent.id(),
                timing.link_timeout
            );
            if !say_hello(&mut conn, agent, timing.link_timeout).await? {
                return Ok(());
            }
            heard = Instant::now();
        }
        let now = Instant::now();
        let dt = now.duration_since(last).as_secs_f64() * timing.speedup;
        last = now;
        let out = agent.step(dt, &inbox);
        inbox.clear();
        if agent.is_dead() {
            return Ok(());
        }
        for m in &out {
            conn.write_message(m).await?;
        }
        conn.write_message(&agent.update()).await?;
    }
}

/// Says Hello; on a signed link waits for the Welcome that opens the session, saying
/// Hello again (with a new nonce) after each `link_timeout` without one. False when
/// the executive closed the link first.
async fn say_hello<S: AsyncRead + AsyncWrite + Unpin>(
    conn: &mut AgentEnd<S>,
    agent: &SimAgent,
    link_timeout: Duration,
) -> Result<bool, LinkError> {
    conn.say_hello(&agent.hello()).await?;
    if !conn.core().is_signed() {
        return Ok(true);
    }
    let before = conn.core().sessions_opened();
    loop {
        match tokio::time::timeout(link_timeout, conn.read_message()).await {
            Err(_) => conn.say_hello(&agent.hello()).await?,
            Ok(Ok(None)) => return Ok(false),
            Ok(Err(e)) => return Err(e),
            Ok(Ok(Some(_))) if conn.core().sessions_opened() > before => return Ok(true),
            // Nothing but the Welcome verifies before the session opens; whatever else
            // the core lets through (an unsigned peer on an optional link) waits.
            Ok(Ok(Some(_))) => {}
        }
    }
}

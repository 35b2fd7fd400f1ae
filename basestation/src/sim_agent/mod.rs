//! Simulated agents (thesis 4.1.1-4.1.2) that speak the same protocol over the same
//! transports as real agents, so one can replace a real rover or astronaut exactly:
//! `basestation sim-agent --mission FILE --agent ID`.
//!
//! [`SimAgent`] is the behaviour as a plain `step(dt, inbox)` struct; [`run`] is the
//! thin task that connects it (TCP, or the far end of a serial link), says Hello,
//! steps it at the update rate and reconnects when the link drops.

mod model;
mod picture;

use std::time::{Duration, Instant};

use protocol::{Signer, ToAgent, ToExecutive, Verifier};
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
    period: Duration,
    verifier: Option<crate::link::SharedVerifier>,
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
    let verifier = link
        .key
        .clone()
        .map(|k| std::sync::Arc::new(std::sync::Mutex::new(Verifier::new(k, true))));
    Ok(Prepared {
        agent: SimAgent::new(spec, mission.scenario.tasks.clone(), mission.sim.clone()),
        link,
        me,
        period: Duration::from_secs_f64(1.0 / mission.sim.update_hz),
        verifier,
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
        period,
        verifier,
    } = prepare(mission, id)?;
    tokio::pin!(stop);
    loop {
        let attempt = async {
            let Some(stream) = open_stream(&link, id, addr).await? else {
                return Ok(None);
            };
            let ended = session(
                &mut agent,
                stream,
                me.clone(),
                &link,
                verifier.clone(),
                mission.speedup,
                period,
            )
            .await;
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
        period,
        verifier,
    } = prepare(mission, id)?;
    let ended = tokio::select! {
        () = stop => None,
        r = session(&mut agent, stream, me, &link, verifier, mission.speedup, period) => Some(r),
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

/// One connected session: Hello, then updates at the update rate and the agent's
/// own messages as they happen. Ends when the link fails or the agent dies.
async fn session<S: AsyncRead + AsyncWrite + Unpin>(
    agent: &mut SimAgent,
    stream: S,
    me: protocol::Name,
    link: &crate::mission::AgentLink,
    verifier: Option<crate::link::SharedVerifier>,
    speedup: f64,
    period: Duration,
) -> Result<(), LinkError> {
    let signer = link.key.clone().map(Signer::new);
    let mut conn: Connection<S, ToExecutive, ToAgent> =
        Connection::new(stream, me, link.framing.into(), signer, verifier);
    conn.write_message(&agent.hello()).await?;
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last = Instant::now();
    let mut inbox: Vec<ToAgent> = Vec::new();
    loop {
        tokio::select! {
            got = conn.read_message() => match got? {
                Some(m) => {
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
        let now = Instant::now();
        let dt = now.duration_since(last).as_secs_f64() * speedup;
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

//! The thin tokio shell around [`Executive`]: link events and the 10 Hz monitor tick
//! in, messages, planning calls, log records, snapshots and events out. The planner
//! runs on a blocking thread; a newer request cancels an older one.

use std::collections::HashMap;
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;
use tokio::sync::{broadcast, mpsc, watch};

use super::core::{Effect, ExecConfig, Executive, Input, PlanRequest};
use super::event::{ExecEvent, MissionSummary, TimedEvent};
use super::interface::{InterfaceMerge, Interfaces};
use super::snapshot::Snapshot;
use crate::ids::AgentId;
use crate::link::{LinkEvent, LinkServer};
use crate::mission::Mission;
use crate::mission_log::MissionLog;
use crate::planner::{CancelToken, Planner};
use protocol::ToAgent;

/// Link events buffered between the server and the executive.
const LINK_QUEUE: usize = 4096;

/// What a running mission lets others watch.
#[derive(Clone)]
pub struct Observers {
    /// The latest snapshot, refreshed at the monitor rate.
    pub snapshot: watch::Receiver<Snapshot>,
    /// Every event as it happens.
    pub events: broadcast::Sender<TimedEvent>,
    /// Astronaut interfaces beside the links (the web panel) speak through this.
    pub interfaces: Interfaces,
}

/// Why a mission could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The listener address could not be read back.
    #[error("agent listener failed: {0}")]
    Listener(std::io::Error),
}

/// Runs a whole mission: the link server on `listener` (and the serial radios), the
/// executive, until the mission ends or `shutdown` completes. `ready` receives the
/// observers as soon as the mission is up.
pub async fn run_mission(
    mission: &Mission,
    listener: TcpListener,
    log: MissionLog,
    shutdown: impl Future<Output = ()>,
    ready: impl FnOnce(Observers),
) -> Result<MissionSummary, RunError> {
    let (link_tx, link_rx) = mpsc::channel(LINK_QUEUE);
    let server = LinkServer::new(mission, link_tx, log.clone());
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut stop_server = stop_rx.clone();
    let tcp = tokio::spawn(Arc::clone(&server).serve_tcp(listener, async move {
        let _ = stop_server.changed().await;
    }));
    server.spawn_serial(mission);
    let cfg = ExecConfig {
        speedup: mission.speedup,
        planner: mission.planner.clone(),
        monitor: mission.monitor.clone(),
        team_timeout_s: mission.monitor.team_timeout_s,
    };
    let exec = Executive::new(mission.scenario.clone(), cfg);
    let (snap_tx, snap_rx) = watch::channel(exec.snapshot());
    let (events_tx, _) = broadcast::channel(1024);
    let (interfaces, merge) = Interfaces::new();
    // Poses, paths and tasks for Foxglove's 3D panel, beside the raw topics.
    let scene = log.is_enabled().then(|| {
        let record = crate::mission_log::foxglove::record(
            log.clone(),
            snap_rx.clone(),
            mission.scenario.clone(),
        );
        tokio::spawn(record)
    });
    ready(Observers {
        snapshot: snap_rx,
        events: events_tx.clone(),
        interfaces,
    });
    let summary = drive(exec, (link_rx, merge), &log, &snap_tx, &events_tx, shutdown).await;
    drop(snap_tx);
    if let Some(scene) = scene {
        let _ = scene.await;
    }
    let _ = stop_tx.send(true);
    drop(stop_rx);
    let _ = tcp.await;
    // Every link and radio loop ends, so nothing writes to the log after this returns.
    server.shutdown(Duration::from_secs(2)).await;
    Ok(summary)
}

struct Shell<'a> {
    started: Instant,
    /// Mission clock rate, for the shell's own events.
    speedup: f64,
    outboxes: HashMap<AgentId, (u64, mpsc::Sender<ToAgent>)>,
    cancel: Option<CancelToken>,
    plan_tx: mpsc::Sender<Input>,
    log: &'a MissionLog,
    events: &'a broadcast::Sender<TimedEvent>,
    summary: Option<MissionSummary>,
}

async fn drive(
    mut exec: Executive,
    (mut link_rx, mut interface): (mpsc::Receiver<LinkEvent>, InterfaceMerge),
    log: &MissionLog,
    snap_tx: &watch::Sender<Snapshot>,
    events: &broadcast::Sender<TimedEvent>,
    shutdown: impl Future<Output = ()>,
) -> MissionSummary {
    let (plan_tx, mut plan_rx) = mpsc::channel(8);
    let mut shell = Shell {
        started: Instant::now(),
        speedup: exec.cfg.speedup,
        outboxes: HashMap::new(),
        cancel: None,
        plan_tx,
        log,
        events,
        summary: None,
    };
    let period = Duration::from_secs_f64(1.0 / exec.cfg.monitor.rate_hz);
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    loop {
        let input = tokio::select! {
            () = &mut shutdown => break,
            Some(ev) = link_rx.recv() => shell.link_input(ev).map(|i| interface.on_link(i)),
            Some(m) = interface.recv() => interface.on_interface(m, shell.started.elapsed().as_secs_f64()),
            Some(planned) = plan_rx.recv() => Some(planned),
            _ = tick.tick() => {
                snap_tx.send_replace(exec.snapshot());
                Some(Input::Tick)
            }
        };
        let Some(input) = input else { continue };
        let now = shell.started.elapsed().as_secs_f64();
        let effects = exec.handle(now, input);
        shell.apply(effects);
        if let Some(summary) = shell.summary.take() {
            snap_tx.send_replace(exec.snapshot());
            if let Some(c) = &shell.cancel {
                c.cancel();
            }
            // Give the connection tasks a moment to write the last messages.
            tokio::time::sleep(Duration::from_millis(50)).await;
            return summary;
        }
    }
    if let Some(c) = &shell.cancel {
        c.cancel();
    }
    let summary = exec.summary();
    log.record("/executive/summary", &summary);
    summary
}

impl Shell<'_> {
    fn link_input(&mut self, ev: LinkEvent) -> Option<Input> {
        Some(match ev {
            LinkEvent::Connected {
                agent,
                conn,
                peer,
                outbox,
            } => {
                self.outboxes.insert(agent.clone(), (conn, outbox));
                Input::Connected { agent, conn, peer }
            }
            LinkEvent::Disconnected {
                agent,
                conn,
                reason,
            } => {
                if self.outboxes.get(&agent).is_some_and(|(c, _)| *c == conn) {
                    self.outboxes.remove(&agent);
                }
                Input::Disconnected {
                    agent,
                    conn,
                    reason,
                }
            }
            LinkEvent::Refused { peer, reason } => Input::Refused { peer, reason },
            LinkEvent::Message {
                agent, message, at, ..
            } => Input::Message {
                agent,
                message,
                at_s: at.saturating_duration_since(self.started).as_secs_f64(),
            },
        })
    }

    fn apply(&mut self, effects: Vec<Effect>) {
        for effect in effects {
            match effect {
                Effect::Send { agent, message } => self.send(agent.as_str(), message),
                Effect::Plan(request) => self.plan(request),
                Effect::Event(e) => {
                    self.log.record("/executive/event", &e);
                    let _ = self.events.send(e);
                }
                Effect::PlanApplied(plan) => self.log.record("/executive/plan", &*plan),
                Effect::Finished(summary) => {
                    self.log.record("/executive/summary", &summary);
                    self.summary = Some(summary);
                }
            }
        }
    }

    fn send(&mut self, agent: &str, message: ToAgent) {
        let Some((_, outbox)) = self.outboxes.get(agent) else {
            return;
        };
        if let Err(mpsc::error::TrySendError::Full(_)) = outbox.try_send(message) {
            // A link this far behind is of no use: closing it (dropping its outbox)
            // makes the agent reconnect, and the step under way is then sent afresh,
            // so no command is lost for good.
            self.outboxes.remove(agent);
            tracing::warn!("{agent}: outbox full, closing its link");
            let e = TimedEvent {
                t_s: self.started.elapsed().as_secs_f64() * self.speedup,
                event: ExecEvent::OutboxFull {
                    agent: agent.into(),
                },
            };
            self.log.record("/executive/event", &e);
            let _ = self.events.send(e);
        }
    }

    fn plan(&mut self, request: PlanRequest) {
        // The scenario each plan starts from, so any decision can be replayed offline.
        self.log
            .record("/executive/plan_request", &request.scenario);
        if let Some(old) = self.cancel.take() {
            old.cancel();
        }
        let cancel = CancelToken::new();
        self.cancel = Some(cancel.clone());
        let tx = self.plan_tx.clone();
        tokio::task::spawn_blocking(move || {
            let result = Planner::plan(&request.scenario, &request.budget, &cancel, |_| {});
            let _ = tx.blocking_send(Input::Planned {
                generation: request.generation,
                result,
            });
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_outbox_closes_the_link_instead_of_losing_the_command_silently() {
        let log = MissionLog::disabled();
        let (events, mut seen) = broadcast::channel(4);
        let (plan_tx, _plan_rx) = mpsc::channel(1);
        let (outbox, mut rx) = mpsc::channel(1);
        let mut shell = Shell {
            started: Instant::now(),
            speedup: 1.0,
            outboxes: HashMap::from([(AgentId::from("rover1"), (7, outbox))]),
            cancel: None,
            plan_tx,
            log: &log,
            events: &events,
            summary: None,
        };
        shell.send("rover1", ToAgent::Stop);
        assert!(shell.outboxes.contains_key("rover1"), "room for one");
        shell.send("rover1", ToAgent::Stop);
        assert!(!shell.outboxes.contains_key("rover1"));
        assert!(matches!(
            seen.try_recv().map(|e| e.event),
            Ok(ExecEvent::OutboxFull { agent }) if agent == "rover1"
        ));
        // The connection drains what was queued, then sees its outbox closed.
        assert_eq!(rx.try_recv(), Ok(ToAgent::Stop));
        assert_eq!(rx.try_recv(), Err(mpsc::error::TryRecvError::Disconnected));
    }
}

//! An astronaut that says Hello and then never moves, though its plan has it walk
//! (issue 16, defect 1): it keeps its text-framed link, because every message sent to
//! it stays finite, and once it is later than the re-plan threshold the team is
//! re-planned around it and finishes the mission.

use std::time::Duration;

use basestation::executive::{ExecEvent, TimedEvent, run_mission};
use basestation::link::{Connection, link_core};
use basestation::mission::Mission;
use basestation::mission_log::MissionLog;
use basestation::planner::scenario::AgentSpec;
use basestation::sim_agent;
use protocol::{AgentKind, AstronautStatus, Framing, Hello, ToAgent, ToExecutive, Update};
use tokio::net::TcpStream;
use tokio::sync::watch;

use super::executive_harness::{WALL_LIMIT, having, mission};

/// The agent that stands still.
const STILL: &str = "astronaut0";

#[test]
fn a_text_framed_astronaut_that_never_moves_keeps_its_link_and_is_planned_around() {
    let mut m = mission("thesis-base", 20.0);
    m.agents
        .iter_mut()
        .find(|a| a.id == STILL)
        .expect("the astronaut")
        .framing = Framing::Text;
    let (events, links) = run_with_still_astronaut(&m);

    let walks = having(&events, |e| {
        matches!(e, ExecEvent::Dispatched { agent, command, .. }
            if agent == STILL && command.starts_with("goto"))
    });
    assert!(
        !walks.is_empty(),
        "the premise: its plan has it walk: {events:#?}"
    );
    let dropped = having(
        &events,
        |e| matches!(e, ExecEvent::AgentDisconnected { agent, .. } if agent == STILL),
    );
    assert!(
        dropped.is_empty() && links == 1,
        "its link never drops ({links} links): {dropped:#?}"
    );
    let stalled = having(
        &events,
        |e| matches!(e, ExecEvent::Stalled { agent, delay_s } if agent == STILL && delay_s.is_finite()),
    );
    let stalled_at = stalled
        .first()
        .map(|e| e.t_s)
        .unwrap_or_else(|| panic!("never planned around: {events:#?}"));
    let replanned = events
        .iter()
        .any(|e| e.t_s >= stalled_at && matches!(e.event, ExecEvent::PlanApplied { .. }));
    assert!(replanned, "a plan without it is applied: {events:#?}");
    let late_walks = events.iter().any(|e| {
        e.t_s > stalled_at
            && matches!(&e.event, ExecEvent::Dispatched { agent, command, .. }
                if agent == STILL && command.starts_with("goto"))
    });
    assert!(!late_walks, "no more walks for it: {events:#?}");
    assert!(
        events
            .iter()
            .any(|e| matches!(e.event, ExecEvent::MissionComplete { .. })),
        "the rest of the team ends the mission: {events:#?}"
    );
}

/// Runs `m` with a simulated agent for everyone but [`STILL`], which [`stand_still`]
/// plays; returns every event and how many links the still astronaut opened.
fn run_with_still_astronaut(m: &Mission) -> (Vec<TimedEvent>, usize) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", 0))
            .await
            .expect("bind loopback");
        let addr = listener.local_addr().expect("address");
        let (stop_tx, stop_rx) = watch::channel(false);
        let mut agents = Vec::new();
        for a in m.scenario.agents.iter().filter(|a| a.id != STILL) {
            let (m, id, mut stop) = (m.clone(), a.id.clone(), stop_rx.clone());
            agents.push(tokio::spawn(async move {
                let _ = sim_agent::run(&m, &id, addr, async move {
                    let _ = stop.changed().await;
                })
                .await;
            }));
        }
        let spec = m
            .scenario
            .agents
            .iter()
            .find(|a| a.id == STILL)
            .cloned()
            .expect("the astronaut");
        let still = tokio::spawn(stand_still(spec, addr, stop_rx.clone()));
        let (events_tx, mut events_rx) = tokio::sync::mpsc::unbounded_channel();
        let summary = run_mission(
            m,
            listener,
            MissionLog::disabled(),
            tokio::time::sleep(WALL_LIMIT),
            |obs| {
                let mut rx = obs.events.subscribe();
                tokio::spawn(async move {
                    while let Ok(e) = rx.recv().await {
                        if events_tx.send(e).is_err() {
                            break;
                        }
                    }
                });
            },
        )
        .await
        .expect("the mission runs");
        let _ = stop_tx.send(true);
        for a in agents {
            let _ = a.await;
        }
        let links = still.await.expect("the still astronaut");
        // The forwarding task ends with the mission's event channel.
        let mut events = Vec::new();
        while let Some(e) = events_rx.recv().await {
            events.push(e);
        }
        eprintln!("summary: {summary:?}");
        (events, links)
    })
}

/// The astronaut `spec` over the text framing: says Hello, then reports the same
/// place five times a second, answers every approval with yes and obeys nothing
/// else; reconnects when its link drops. Returns the number of links it opened.
async fn stand_still(
    spec: AgentSpec,
    addr: std::net::SocketAddr,
    mut stop: watch::Receiver<bool>,
) -> usize {
    let me = protocol::name(&spec.id).expect("id fits");
    let mut links = 0;
    while !*stop.borrow() {
        let Ok(stream) = TcpStream::connect(addr).await else {
            tokio::time::sleep(Duration::from_millis(100)).await;
            continue;
        };
        links += 1;
        let mut conn: Connection<TcpStream, ToExecutive, ToAgent> =
            Connection::new(stream, link_core(me.clone(), Framing::Text, None));
        let hello = ToExecutive::Hello(Hello {
            name: me.clone(),
            kind: AgentKind::Astronaut,
            competences: spec
                .competences
                .iter()
                .filter_map(|c| protocol::name(c))
                .collect(),
            protocol_version: protocol::PROTOCOL_VERSION,
            nonce: None,
        });
        if conn.write_message(&hello).await.is_err() {
            continue;
        }
        let update = ToExecutive::Update(Update {
            x: spec.position[0] as f32,
            y: spec.position[1] as f32,
            heading: 0.0,
            speed: 0.0,
            energy: spec.energy as f32,
            astronaut: Some(AstronautStatus {
                disabled: false,
                require_help: false,
                help: None,
            }),
        });
        let mut tick = tokio::time::interval(Duration::from_millis(200));
        loop {
            let reply = tokio::select! {
                _ = stop.changed() => return links,
                got = conn.read_message() => match got {
                    Ok(Some(m)) => match m.message {
                        ToAgent::ApprovalRequest { task, .. } => {
                            Some(ToExecutive::Answer { task, yes: true })
                        }
                        _ => None,
                    },
                    // The executive closed the link: connect again.
                    Ok(None) | Err(_) => break,
                },
                _ = tick.tick() => Some(update.clone()),
            };
            if let Some(r) = reply
                && conn.write_message(&r).await.is_err()
            {
                break;
            }
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    links
}

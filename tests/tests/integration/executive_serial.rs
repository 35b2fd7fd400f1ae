//! A mission with one agent behind a serial radio: the executive opens the slave side
//! of a pty pair as that agent's radio, and the agent's simulator speaks over the
//! master side, as it would over the far radio of a modem pair. Unsigned, and signed,
//! where the radio carries the Hello/Welcome exchange that opens a session.

use std::time::{Duration, Instant};

use basestation::demo::run_with_sim_agents;
use basestation::executive::ExecEvent;
use basestation::mission::TransportKind;
use basestation::sim_agent::pty::PtyMaster;
use basestation::sim_agent::{self, SimExit};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use protocol::Key;

use super::executive_harness::{WALL_LIMIT, mission};

/// The agent flown over the radio.
const AGENT: &str = "rover1";

#[test]
fn an_agent_on_a_serial_radio_link_registers_and_completes_its_tasks() {
    fly_over_a_radio(None);
}

#[test]
fn a_signed_agent_on_a_serial_radio_opens_a_session_and_completes_its_tasks() {
    fly_over_a_radio(Some(Key::new([0x2d; 32])));
}

/// Flies a mission with [`AGENT`] behind a pty radio, signing with `key` when given,
/// and checks that it registers over the radio and does all its tasks.
fn fly_over_a_radio(key: Option<Key>) {
    let pty = nix::pty::openpty(None, None).expect("a pty pair");
    let mut raw = tcgetattr(&pty.slave).expect("the slave's terminal settings");
    cfmakeraw(&mut raw);
    tcsetattr(&pty.slave, SetArg::TCSANOW, &raw).expect("raw mode");
    let radio = nix::unistd::ttyname(&pty.slave).expect("the slave's path");

    let mut m = mission("thesis-base", 20.0);
    let link = m
        .agents
        .iter_mut()
        .find(|a| a.id == AGENT)
        .expect("the agent is in the mission");
    link.transport = TransportKind::Serial;
    link.device = Some(radio.clone());
    let variant = if key.is_some() { "signed" } else { "unsigned" };
    link.key = key;

    let log = std::env::temp_dir().join(format!(
        "executive-serial-{variant}-{}.mcap",
        std::process::id()
    ));
    let started = Instant::now();
    // On a thread of its own, so a mission that never lets go of its log (a radio
    // loop outliving the mission) fails the test instead of hanging it.
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let log_path = log.clone();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("tokio runtime");
        let mut events = Vec::new();
        let (summary, sim) = rt.block_on(async {
            let master = PtyMaster::new(pty.master).expect("the master as a tokio stream");
            let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
            let sim_mission = m.clone();
            let sim = tokio::spawn(async move {
                sim_agent::run_on(&sim_mission, AGENT, master, async move {
                    let _ = stop_rx.changed().await;
                })
                .await
            });
            // The TCP agents are simulated as usual; the one for the serial agent finds
            // no `agent_device` and ends at once, leaving the radio to the simulator
            // above, which stays on the radio until the mission has returned.
            let summary =
                run_with_sim_agents(&m, Some(&log_path), WALL_LIMIT, |e| events.push(e.clone()))
                    .await;
            let _ = stop_tx.send(true);
            (summary, sim.await)
        });
        let _ = done_tx.send((summary, sim, events, pty.slave));
    });
    let (summary, sim, events, slave) = done_rx
        .recv_timeout(Duration::from_secs(50))
        .expect("the mission and its log end while the radio agent is still on the link");
    let took = started.elapsed();
    let summary = summary.unwrap_or_else(|e| panic!("mission did not complete: {e}\n{events:#?}"));
    eprintln!("serial mission: {took:?} wall");
    assert!(took < Duration::from_secs(30), "took {took:?}");
    assert!(
        matches!(sim, Ok(Ok(SimExit::Stopped))),
        "the simulator ran until stopped: {sim:?}"
    );
    drop(slave);
    let read = basestation::mission_log::summarize_file(&log).expect("the log reads back");
    assert!(!read.truncated, "the log was finished cleanly");
    assert!(read.end.is_some(), "the summary is in the log");
    let _ = std::fs::remove_file(&log);

    let peer = events.iter().find_map(|e| match &e.event {
        ExecEvent::AgentConnected { agent, peer } if agent == AGENT => Some(peer.clone()),
        _ => None,
    });
    assert_eq!(
        peer,
        Some(format!("serial {}", radio.display())),
        "{AGENT} registers over the radio"
    );
    let mine: Vec<&basestation::ids::TaskId> = events
        .iter()
        .filter_map(|e| match &e.event {
            ExecEvent::TaskStarted { task, agents } if agents.iter().any(|a| a == AGENT) => {
                Some(task)
            }
            _ => None,
        })
        .collect();
    assert!(!mine.is_empty(), "{AGENT} was given tasks: {events:#?}");
    for task in &mine {
        assert!(
            events
                .iter()
                .any(|e| matches!(&e.event, ExecEvent::TaskDone { task: t, .. } if t == *task)),
            "{AGENT}'s task {task} is done"
        );
    }
    assert_eq!(summary.tasks_done, summary.tasks_total, "{summary:?}");
    assert!(summary.abandoned.is_empty(), "{summary:?}");
}

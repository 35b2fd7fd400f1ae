//! The link server in a running mission: legacy text-framed and binary agents side by
//! side; a signed agent keeps flying while a forged Hello is refused and a replayed one
//! gets no further than its Welcome.

use std::time::Duration;

use basestation::demo::run_with_sim_agents_on;
use basestation::executive::ExecEvent;
use protocol::frame::{self, Envelope};
use protocol::{AgentKind, Framing, Hello, Key, NONCE_LEN, SessionId, Signer, ToExecutive};
use tokio::io::AsyncWriteExt;

use super::executive_harness::{WALL_LIMIT, done_tasks, log_path, mission, run, tasks_of};

#[test]
fn legacy_text_agents_and_framed_agents_fly_the_same_mission() {
    let mut m = mission("thesis-base", 20.0);
    for id in ["rover1", "astronaut0"] {
        m.agents
            .iter_mut()
            .find(|a| a.id == id)
            .expect("agent")
            .framing = Framing::Text;
    }
    let log = log_path("text-and-framed");
    let (summary, events) = run(&m, Some(&log));
    let plans = basestation::mission_log::summarize_file(&log)
        .expect("the log reads back")
        .plans;
    let _ = std::fs::remove_file(&log);
    let [plan] = plans.as_slice() else {
        panic!("one plan, nothing re-planned: {plans:#?}")
    };
    // Every task the plan gives an agent, text-framed or binary, is done: a
    // framing that loses a Done or an Arrived leaves one open.
    let done = done_tasks(&events);
    for id in ["rover1", "astronaut0", "rover2"] {
        let tasks = tasks_of(plan, id);
        assert!(!tasks.is_empty(), "the plan gives {id} work: {plan:#}");
        for task in &tasks {
            assert!(
                done.iter().any(|(_, d)| d == task),
                "{id}'s {task} is never done: {events:#?}"
            );
        }
    }
    assert_eq!(summary.tasks_done, summary.tasks_total, "{summary:?}");
    assert_eq!(summary.tasks_done, done.len());
}

/// A Hello signed as an agent opens a session: over its nonce.
fn signed_hello(key: &Key, nonce: u8) -> Vec<u8> {
    let na = [nonce; NONCE_LEN];
    let hello = ToExecutive::Hello(Hello {
        name: protocol::name("rover1").expect("name"),
        kind: AgentKind::Rover,
        competences: Default::default(),
        protocol_version: protocol::PROTOCOL_VERSION,
        nonce: Some(na),
    });
    let env = Envelope::new(protocol::name("rover1").expect("name"), 0, hello);
    let mut out = vec![0u8; frame::MAX_FRAME];
    let signer = Signer::new(key.clone());
    let signing = frame::Signing {
        signer: &signer,
        session: SessionId::opening(na),
        counter: 0,
    };
    let n = frame::encode(&env, Some(signing), &mut out).expect("encode");
    out.truncate(n);
    out
}

/// Connects to the mission and sends one first frame, as an impostor would, then
/// stays on the link (reading whatever it is answered) until the server closes it.
async fn impostor(addr: std::net::SocketAddr, frame: &[u8]) {
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    s.write_all(frame).await.expect("write");
    let mut buf = [0u8; 256];
    let _ = tokio::time::timeout(Duration::from_secs(5), async {
        while let Ok(n) = tokio::io::AsyncReadExt::read(&mut s, &mut buf).await {
            if n == 0 {
                break;
            }
        }
    })
    .await;
}

#[test]
fn forged_and_replayed_hellos_of_a_signed_agent_are_refused_and_the_mission_goes_on() {
    let key = Key::new([42; 32]);
    let mut m = mission("thesis-base", 20.0);
    // A replayed Hello waits this long for a frame of its session before it is refused.
    m.monitor.hello_timeout_s = 1.0;
    m.agents
        .iter_mut()
        .find(|a| a.id == "rover1")
        .expect("rover1")
        .key = Some(key.clone());
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let mut events = Vec::new();
    let summary = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", 0))
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (seen_tx, mut seen_rx) = tokio::sync::mpsc::unbounded_channel();
        let attack = tokio::spawn(async move {
            // Once the real rover1 flies, someone tries to take its place: with a
            // Hello signed with another key, then with a good Hello of an earlier
            // session, which is what a recording of rover1's link holds.
            while let Some(id) = seen_rx.recv().await {
                if id == "rover1" {
                    break;
                }
            }
            impostor(addr, &signed_hello(&Key::new([7; 32]), 1)).await;
            impostor(addr, &signed_hello(&key, 2)).await;
        });
        let r = run_with_sim_agents_on(listener, &m, None, WALL_LIMIT, |e| {
            if let ExecEvent::AgentConnected { agent, .. } = &e.event {
                let _ = seen_tx.send(agent.clone());
            }
            events.push(e.clone());
        })
        .await;
        attack.abort();
        r
    });
    let summary = summary.unwrap_or_else(|e| panic!("mission failed: {e}"));
    let refusals: Vec<&str> = events
        .iter()
        .filter_map(|e| match &e.event {
            ExecEvent::LinkRefused { reason, .. } => Some(reason.as_str()),
            _ => None,
        })
        .collect();
    assert!(
        refusals.iter().any(|r| r.contains("bad signature")),
        "forged Hello refused: {refusals:?}"
    );
    assert!(
        refusals
            .iter()
            .any(|r| r.contains("no frame signed in the new session")),
        "replayed Hello answered but refused: {refusals:?}"
    );
    let rover1_links = events
        .iter()
        .filter(
            |e| matches!(&e.event, ExecEvent::AgentConnected { agent, .. } if agent == "rover1"),
        )
        .count();
    assert_eq!(rover1_links, 1, "no impostor took rover1's place");
    let rover1_worked = events
        .iter()
        .any(|e| matches!(&e.event, ExecEvent::TaskStarted { agents, .. } if agents.iter().any(|a| a == "rover1")));
    assert!(rover1_worked, "the signed rover1 kept flying");
    assert!(summary.tasks_done > 0);
}

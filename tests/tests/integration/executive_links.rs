//! The link server in a running mission: legacy text-framed and binary agents side by
//! side; a signed agent keeps flying while forged and replayed frames are refused.

use std::time::Duration;

use basestation::demo::run_with_sim_agents_on;
use basestation::executive::ExecEvent;
use basestation::mission::FramingKind;
use protocol::frame::{self, Envelope};
use protocol::{AgentKind, Hello, Key, Signer, ToExecutive};
use tokio::io::AsyncWriteExt;

use super::executive_harness::{WALL_LIMIT, mission, run};

#[test]
fn legacy_text_agents_and_framed_agents_fly_the_same_mission() {
    let mut m = mission("thesis-base", 20.0);
    for id in ["rover1", "astronaut0"] {
        m.agents
            .iter_mut()
            .find(|a| a.id == id)
            .expect("agent")
            .framing = FramingKind::Text;
    }
    let (summary, events) = run(&m, None);
    for id in ["rover1", "astronaut0", "rover2"] {
        let got_work = events
            .iter()
            .any(|e| matches!(&e.event, ExecEvent::Dispatched { agent, .. } if agent == id));
        assert!(got_work, "{id} was dispatched work");
    }
    assert!(summary.tasks_done > 0);
}

fn signed_hello(key: &Key, now_us: u64) -> Vec<u8> {
    let hello = ToExecutive::Hello(Hello {
        name: protocol::name("rover1").expect("name"),
        kind: AgentKind::Rover,
        competences: Default::default(),
        protocol_version: protocol::PROTOCOL_VERSION,
    });
    let env = Envelope::new(protocol::name("rover1").expect("name"), 0, hello);
    let mut out = vec![0u8; frame::MAX_FRAME];
    let mut signer = Signer::new(key.clone());
    let n = frame::encode(&env, Some((&mut signer, now_us)), &mut out).expect("encode");
    out.truncate(n);
    out
}

/// Connects to the mission and sends one first frame, as an impostor would.
async fn impostor(addr: std::net::SocketAddr, frame: &[u8]) {
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    s.write_all(frame).await.expect("write");
    // The server closes a refused link; wait for that rather than for a fixed time.
    let mut buf = [0u8; 64];
    let _ = tokio::time::timeout(
        Duration::from_secs(5),
        tokio::io::AsyncReadExt::read(&mut s, &mut buf),
    )
    .await;
}

#[test]
fn forged_and_replayed_frames_of_a_signed_agent_are_refused_and_the_mission_goes_on() {
    let key = Key::new([42; 32]);
    let mut m = mission("thesis-base", 20.0);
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
            // Only once the real rover1 is registered does its replay window hold a
            // newer timestamp than the recorded frame's.
            while let Some(id) = seen_rx.recv().await {
                if id == "rover1" {
                    break;
                }
            }
            impostor(addr, &signed_hello(&Key::new([7; 32]), u64::MAX / 2)).await;
            impostor(addr, &signed_hello(&key, 1)).await;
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
        refusals.iter().any(|r| r.contains("replay")),
        "replayed Hello refused: {refusals:?}"
    );
    let rover1_worked = events
        .iter()
        .any(|e| matches!(&e.event, ExecEvent::TaskStarted { agents, .. } if agents.iter().any(|a| a == "rover1")));
    assert!(rover1_worked, "the signed rover1 kept flying");
    assert!(summary.tasks_done > 0);
}

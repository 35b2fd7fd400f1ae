//! The JSON API and the WebSocket against a real server on 127.0.0.1:0.

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::Message;

use crate::{Demo, http};

fn ids(v: &serde_json::Value, key: &str) -> Vec<String> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is a list: {v}"))
        .iter()
        .map(|x| x["id"].as_str().expect("an id").to_string())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_snapshot_is_json_with_every_agent_and_task_of_the_scenario() {
    let demo = Demo::start(5.0).await;
    let scenario = basestation::planner::builtin::scenario("thesis-base").expect("built-in");
    let s = demo.snapshot().await;
    let agents: Vec<String> = scenario.agents.iter().map(|a| a.id.clone()).collect();
    let tasks: Vec<String> = scenario.tasks.iter().map(|t| t.id.clone()).collect();
    assert_eq!(ids(&s, "agents"), agents);
    assert_eq!(ids(&s, "tasks"), tasks);
    for key in [
        "mission_s",
        "plan",
        "schedule",
        "energy",
        "approvals",
        "events",
        "tools",
    ] {
        assert!(s.get(key).is_some(), "missing {key}");
    }
    // Once planned: every agent has a schedule row and energy curves, every task its
    // type and place, and the links are up.
    demo.wait_for(15, "plan", |s| !s["plan"].is_null()).await;
    let s = demo.snapshot().await;
    assert_eq!(s["schedule"].as_array().map(Vec::len), Some(agents.len()));
    assert_eq!(s["energy"].as_array().map(Vec::len), Some(agents.len()));
    for a in s["agents"].as_array().expect("agents") {
        assert_eq!(a["link"], "connected", "{a}");
        assert!(
            a["position"][0].is_number() && a["heading"].is_number(),
            "{a}"
        );
    }
    for t in s["tasks"].as_array().expect("tasks") {
        assert!(
            t["type"].is_string() && t["position"][1].is_number() && t["status"].is_string(),
            "{t}"
        );
    }
    let (status, body) = http(demo.addr, "GET", "/api/approvals/t99/image", &[], b"").await;
    assert_eq!(status, 404, "{body}");
    assert!(serde_json::from_str::<serde_json::Value>(&body).is_ok_and(|v| v["error"].is_string()));
}

async fn command(demo: &Demo, token: Option<&str>, body: &str) -> (u16, serde_json::Value) {
    let auth = token.map(|t| format!("Bearer {t}"));
    let mut headers = vec![("Content-Type", "application/json")];
    if let Some(a) = &auth {
        headers.push(("Authorization", a));
    }
    let (status, text) = http(
        demo.addr,
        "POST",
        "/api/astronaut/astronaut0/command",
        &headers,
        body.as_bytes(),
    )
    .await;
    let v = serde_json::from_str(&text).unwrap_or_else(|_| panic!("a JSON answer: {text}"));
    (status, v)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_command_without_the_astronauts_token_is_refused_and_reaches_nobody() {
    let demo = Demo::start(5.0).await;
    demo.wait_for(15, "plan", |s| !s["plan"].is_null()).await;
    let help = r#"{"command":"help"}"#;
    let (status, v) = command(&demo, None, help).await;
    assert_eq!(status, 401, "{v}");
    assert_eq!(v["code"], "token_missing");
    let wrong = "0".repeat(32);
    let (status, v) = command(&demo, Some(&wrong), help).await;
    assert_eq!(status, 403, "{v}");
    assert!(
        v["error"]
            .as_str()
            .is_some_and(|e| e.contains("astronaut0")),
        "{v}"
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    let s = demo.snapshot().await;
    assert!(
        s["agents"][0]["help"].is_null(),
        "a refused call changed nothing: {s}"
    );
    let token = demo.token();
    // Inputs are bounded: the body, the competence, the task.
    let big = format!(
        r#"{{"command":"tool","competence":"{}"}}"#,
        "X".repeat(8000)
    );
    let (status, v) = command(&demo, Some(&token), &big).await;
    assert_eq!(status, 413, "{v}");
    let (status, v) = command(
        &demo,
        Some(&token),
        r#"{"command":"tool","competence":"GRABBING"}"#,
    )
    .await;
    assert_eq!(
        (status, v["code"].as_str()),
        (422, Some("unknown_competence")),
        "{v}"
    );
    let (status, v) = command(&demo, Some(&token), r#"{"command":"done","task":"t99"}"#).await;
    assert_eq!(
        (status, v["code"].as_str()),
        (404, Some("unknown_task")),
        "{v}"
    );
    let (status, v) = command(&demo, Some(&token), "not json").await;
    assert_eq!(status, 400, "{v}");
    let (status, _) = http(
        demo.addr,
        "POST",
        "/api/astronaut/rover1/command",
        &[],
        help.as_bytes(),
    )
    .await;
    assert_eq!(status, 404, "a rover has no panel");
    // A form post from a page elsewhere is not JSON, and is refused.
    let auth = format!("Bearer {token}");
    let (status, _) = http(
        demo.addr,
        "POST",
        "/api/astronaut/astronaut0/command",
        &[("Content-Type", "text/plain"), ("Authorization", &auth)],
        help.as_bytes(),
    )
    .await;
    assert_eq!(status, 415);
    // The right token gets the same call through to the executive, as a radio would.
    let (status, v) = command(&demo, Some(&token), help).await;
    assert_eq!(status, 200, "{v}");
    demo.wait_for(5, "emergency", |s| {
        s["agents"][0]["help"] == "emergency"
            && s["events"].as_array().is_some_and(|e| {
                e.iter()
                    .any(|e| e["kind"] == "help_requested" && e["astronaut"] == "astronaut0")
            })
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_websocket_input_is_dropped_and_the_stream_goes_on() {
    let mut demo = Demo::start(5.0).await;
    let url = format!("ws://{}/api/events", demo.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(&url)
        .await
        .expect("a WebSocket");
    let first = ws.next().await.expect("a message").expect("a frame");
    let first: serde_json::Value =
        serde_json::from_str(first.to_text().expect("text")).expect("JSON");
    assert_eq!(first["type"], "snapshot");
    assert!(first["snapshot"]["agents"].is_array());
    for junk in [
        Message::text("not json"),
        Message::text("{\"type\":"),
        Message::text("{\"type\":\"command\",\"command\":\"help\"}"),
        Message::text("\u{0}\u{1}"),
        Message::binary(vec![0xff; 900]),
    ] {
        ws.send(junk).await.expect("sent");
    }
    ws.send(Message::text(r#"{"type":"ping"}"#))
        .await
        .expect("sent");
    // The stream goes on: the pong, and snapshots and heartbeats after the junk.
    let (mut pong, mut later) = (false, 0);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while !(pong && later >= 3) {
        let m = tokio::time::timeout_at(deadline, ws.next())
            .await
            .expect("messages keep coming")
            .expect("open")
            .expect("a frame");
        let v: serde_json::Value = serde_json::from_str(m.to_text().expect("text")).expect("JSON");
        match v["type"].as_str() {
            Some("pong") => pong = true,
            Some("snapshot" | "heartbeat" | "event") => later += 1,
            other => panic!("unexpected message {other:?}: {v}"),
        }
    }
    // Nothing the junk said reached the executive.
    let s = demo.snapshot().await;
    assert!(s["agents"][0]["help"].is_null(), "{s}");
    // An oversized message ends only that connection.
    ws.send(Message::text("x".repeat(4096)))
        .await
        .expect("sent");
    let closed = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            match ws.next().await {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return true,
                Some(Ok(_)) => {}
            }
        }
    })
    .await;
    assert_eq!(
        closed,
        Ok(true),
        "the oversized message closed the connection"
    );
    let (mut again, _) = tokio_tungstenite::connect_async(&url)
        .await
        .expect("a new WebSocket");
    let m = again.next().await.expect("a message").expect("a frame");
    assert!(m.to_text().expect("text").contains("\"snapshot\""));
    // A stopped server ends its streams.
    demo.stop_ui();
    let ended = tokio::time::timeout(Duration::from_secs(5), async {
        while let Some(Ok(m)) = again.next().await {
            if m.is_close() {
                break;
            }
        }
    })
    .await;
    assert!(ended.is_ok(), "the stream ended with the server");
}

fn astronaut(s: &serde_json::Value) -> &serde_json::Value {
    &s["agents"][0]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn done_leave_and_rejoin_from_the_panel_reach_the_executive() {
    // At 1x, so the simulated astronaut's own report of its task is seconds away.
    let demo = Demo::start(1.0).await;
    let token = demo.token();
    demo.wait_for(20, "the astronaut's task under way", |s| {
        astronaut(s)["current"]["kind"] == "task"
    })
    .await;
    let s = demo.snapshot().await;
    let task = astronaut(&s)["current"]["task_id"]
        .as_str()
        .expect("a task id")
        .to_string();
    let (status, v) = command(
        &demo,
        Some(&token),
        &format!(r#"{{"command":"done","task":"{task}"}}"#),
    )
    .await;
    assert_eq!(status, 200, "{v}");
    demo.wait_for(2, "the astronaut's report", |s| {
        s["tasks"].as_array().is_some_and(|ts| {
            ts.iter().any(|t| {
                t["id"] == task.as_str()
                    && (t["status"] == "done"
                        || t["reported"]
                            .as_array()
                            .is_some_and(|r| r.iter().any(|m| m == "astronaut0")))
            })
        })
    })
    .await;
    let (status, v) = command(&demo, Some(&token), r#"{"command":"leave"}"#).await;
    assert_eq!(status, 200, "{v}");
    demo.wait_for(3, "the astronaut out of the plan", |s| {
        astronaut(s)["left"] == true && astronaut(s)["state"] == "left"
    })
    .await;
    let (status, v) = command(&demo, Some(&token), r#"{"command":"rejoin"}"#).await;
    assert_eq!(status, 200, "{v}");
    demo.wait_for(3, "the astronaut back in the plan", |s| {
        astronaut(s)["left"] == false
            && s["events"].as_array().is_some_and(|e| {
                e.iter()
                    .any(|e| e["kind"] == "astronaut_rejoined" && e["astronaut"] == "astronaut0")
            })
    })
    .await;
}

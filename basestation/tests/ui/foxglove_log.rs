//! The mission log's Foxglove topics, read back from a whole simulated mission.

use std::collections::BTreeMap;
use std::time::Duration;

use basestation::demo::{DemoOptions, demo_mission, load_scenario, run_with_sim_agents};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_log_holds_poses_and_scenes_with_foxgloves_schemas() {
    let opts = DemoOptions {
        speedup: 20.0,
        emergency_at_s: Some(10.0),
        ..DemoOptions::default()
    };
    let mission = demo_mission(&opts, load_scenario("thesis-base").expect("built-in"));
    let path = std::env::temp_dir().join(format!("ui-foxglove-{}.mcap", std::process::id()));
    let summary = run_with_sim_agents(&mission, Some(&path), Duration::from_secs(60), |_| {})
        .await
        .expect("the mission runs");
    assert!(summary.tasks_done > 0);
    let bytes = std::fs::read(&path).expect("the log");
    std::fs::remove_file(&path).ok();

    let mut schemas: BTreeMap<String, (String, String)> = BTreeMap::new();
    let mut first_path: Option<serde_json::Value> = None;
    let mut scenes = 0;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a whole message");
        let topic = m.channel.topic.clone();
        if let Some(s) = &m.channel.schema {
            schemas.insert(topic.clone(), (s.name.clone(), s.encoding.clone()));
            let doc: serde_json::Value = serde_json::from_slice(&s.data).expect("a JSON schema");
            assert_eq!(doc["title"], s.name.as_str(), "the schema names itself");
        }
        if topic == "/foxglove/path/rover1" && first_path.is_none() {
            assert_eq!(m.channel.message_encoding, "json");
            first_path = Some(serde_json::from_slice(&m.data).expect("JSON"));
        }
        if topic == "/foxglove/scene" {
            scenes += 1;
        }
    }
    for agent in ["astronaut0", "rover1", "rover2", "rover3"] {
        for kind in ["path", "plan"] {
            let topic = format!("/foxglove/{kind}/{agent}");
            assert_eq!(
                schemas.get(&topic),
                Some(&(
                    "foxglove.PosesInFrame".to_string(),
                    "jsonschema".to_string()
                )),
                "{topic}"
            );
        }
    }
    assert_eq!(
        schemas.get("/foxglove/scene").map(|s| s.0.as_str()),
        Some("foxglove.SceneUpdate")
    );
    assert!(scenes > 2, "the scene is written as the mission goes");
    // The first pose of rover1's path is where the scenario puts it, on the ground.
    let msg = first_path.expect("a path message");
    assert_eq!(msg["frame_id"], "mission");
    assert!(
        msg["timestamp"]["sec"]
            .as_u64()
            .is_some_and(|s| s > 1_600_000_000)
    );
    let pose = &msg["poses"][0];
    let start = mission
        .scenario
        .agents
        .iter()
        .find(|a| a.id == "rover1")
        .expect("rover1")
        .position;
    let p = &pose["position"];
    assert!(
        (p["x"].as_f64().expect("x") - start[0]).abs() < 1e-4,
        "{pose}"
    );
    assert!(
        (p["y"].as_f64().expect("y") - start[1]).abs() < 1e-4,
        "{pose}"
    );
    assert_eq!(p["z"], 0.0);
    let q = &pose["orientation"];
    let (z, w) = (q["z"].as_f64().expect("z"), q["w"].as_f64().expect("w"));
    assert_eq!(
        (q["x"].as_f64(), q["y"].as_f64()),
        (Some(0.0), Some(0.0)),
        "a turn about up only"
    );
    assert!((z * z + w * w - 1.0).abs() < 1e-9, "a unit quaternion: {q}");
    // The log's own topics are still there.
    let summary = basestation::mission_log::summarize(&bytes).expect("a summary");
    assert!(summary.per_topic.contains_key("/executive/event"));
    assert!(summary.end.is_some());
}

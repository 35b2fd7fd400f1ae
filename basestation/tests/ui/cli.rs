//! The `--ui` flag of the `basestation` binary.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs `basestation args`, killing it after `secs`; returns (exited by itself with
/// success, stdout, stderr).
fn run(args: &[&str], secs: u64) -> (bool, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the basestation binary runs");
    let deadline = Instant::now() + Duration::from_secs(secs);
    let ok = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status.success();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("basestation {args:?} did not exit within {secs} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().expect("output");
    (
        ok,
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_busy_ui_port_is_an_error_that_names_the_flag() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let addr = taken.local_addr().expect("its address").to_string();
    let (ok, stdout, stderr) = run(&["demo", "--ui", &addr], 20);
    assert!(!ok, "{stdout}");
    assert!(stderr.contains(&format!("--ui {addr}")), "{stderr}");
    assert!(
        !stdout.contains("demo: scenario"),
        "the mission did not start: {stdout}"
    );
    let (ok, _, stderr) = run(&["demo", "--ui", "8080"], 20);
    assert!(!ok && stderr.contains("--ui"), "{stderr}");
}

#[test]
fn the_demo_without_its_ui_still_ends_by_itself() {
    let (ok, stdout, stderr) = run(&["demo", "--sim-only", "--json", "--speedup", "40"], 60);
    assert!(ok, "{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).expect("a JSON last line");
    assert!(v["tasks_done"].as_u64().is_some_and(|n| n > 0), "{v}");
    assert!(
        !stdout.contains("UI:") && !stderr.contains("UI:"),
        "--json has no UI"
    );
    let (ok, stdout, stderr) = run(
        &["demo", "--sim-only", "--ui", "off", "--speedup", "40"],
        60,
    );
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("tasks done:") && !stdout.contains("UI:"),
        "{stdout}"
    );
}

#[test]
fn an_emergency_time_that_is_no_mission_time_is_refused_before_the_demo_starts() {
    for bad in ["nan", "inf", "-1", "1e308"] {
        let (ok, stdout, stderr) = run(
            &["demo", "--sim-only", "--ui", "off", "--emergency-at", bad],
            20,
        );
        assert!(!ok, "--emergency-at {bad} was accepted: {stdout}");
        assert!(
            stderr.contains("--emergency-at") && !stdout.contains("demo: scenario"),
            "--emergency-at {bad}: {stderr}{stdout}"
        );
    }
    let (_, _, stderr) = run(
        &["demo", "--sim-only", "--ui", "off", "--emergency-at", "nan"],
        20,
    );
    assert!(stderr.contains("or `none` for no emergency"), "{stderr}");
    // 300 s of wall time at 10x: the demo would end before 3001 s of mission time.
    let (ok, _, stderr) = run(
        &[
            "demo",
            "--sim-only",
            "--ui",
            "off",
            "--emergency-at",
            "3001",
        ],
        20,
    );
    assert!(
        !ok && stderr.contains("beyond the demo's mission horizon of 3000 s"),
        "{stderr}"
    );
}

#[test]
fn the_demo_starts_from_the_scenarios_state() {
    use basestation::planner::scenario::{AgentKind, HelpRequest};
    let mut scenario = basestation::planner::builtin::scenario("thesis-base").expect("built-in");
    let done = scenario.tasks[0].id.clone();
    let rovers: Vec<String> = scenario
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Rover)
        .map(|a| a.id.clone())
        .collect();
    let disabled = rovers[1].clone();
    let astronaut = scenario
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Astronaut)
        .expect("an astronaut")
        .id
        .clone();
    scenario.state.done = vec![done.clone()];
    scenario.state.disabled = vec![disabled.clone()];
    scenario.state.help = vec![HelpRequest {
        astronaut: astronaut.clone(),
        kind: HelpRequest::EMERGENCY.into(),
    }];
    let dir = std::env::temp_dir().join(format!("basestation-state-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch directory");
    let file = dir.join("state.toml");
    std::fs::write(&file, scenario.to_toml_string()).expect("scenario file");
    let (ok, stdout, stderr) = run(
        &[
            "demo",
            "--sim-only",
            "--ui",
            "off",
            "--speedup",
            "40",
            "--scenario",
            file.to_str().expect("utf-8"),
        ],
        60,
    );
    assert!(ok, "{stderr}{stdout}");
    assert!(
        stdout.contains(&format!(
            "demo: from [state]: done, not planned again: {done}"
        )),
        "{stdout}"
    );
    let total = scenario.tasks.len() - 1;
    assert!(
        stdout.contains(&format!(" of {total}\n")),
        "the done task is not counted again: {stdout}"
    );
    // Served at once when a rescuer is connected as the emergency comes in ("sent
    // to"), else by the plan made when one connects: either way one arrives.
    let arrived = "\"kind\":\"help_arrived\"";
    let target = format!("\"target\":\"{astronaut}\"");
    assert!(
        stdout
            .lines()
            .any(|line| line.contains(arrived) && line.contains(&target)),
        "the open emergency is served: {stdout}"
    );
    for line in stdout.lines() {
        assert!(
            !line.contains(&format!("] {disabled}:"))
                && !line.contains(&format!("\"agent\":\"{disabled}\"")),
            "the disabled {disabled} takes part: {line}"
        );
        assert!(
            !line.contains(&format!("\"task\":\"{done}\"")),
            "the done {done} is done again: {line}"
        );
    }
    assert!(
        stdout.contains("\"kind\":\"task_done\""),
        "the other tasks are done: {stdout}"
    );
}

#[test]
fn the_real_rover_takes_an_approved_picture_and_believes_itself_within_half_a_metre_of_the_truth() {
    // Without the scripted emergency the astronaut is free to answer: the lab rover's
    // picture2 needs its yes.
    let log = std::env::temp_dir().join(format!("basestation-real-{}.mcap", std::process::id()));
    let started = Instant::now();
    let (ok, stdout, stderr) = run(
        &[
            "demo",
            "--json",
            "--emergency-at",
            "none",
            "--log",
            log.to_str().expect("utf-8"),
        ],
        90,
    );
    assert!(ok, "{stdout}{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).expect("a JSON last line");
    // The mission's figures are still there.
    for key in [
        "tasks_done",
        "tasks_total",
        "planned_makespan_s",
        "actual_makespan_s",
    ] {
        assert!(v[key].is_number(), "{key} in {v}");
    }
    let real = v["real_rovers"].as_array().expect("real_rovers");
    assert_eq!(real.len(), 1, "{v}");
    let rover = &real[0];
    assert_eq!(rover["name"], "lab_rover", "{v}");
    let point = |p: &serde_json::Value| {
        let x = p["x"].as_f64().expect("x");
        let y = p["y"].as_f64().expect("y");
        (x, y)
    };
    let (bx, by) = point(&rover["believed"]);
    let (tx, ty) = point(&rover["truth"]);
    let error_m = (bx - tx).hypot(by - ty);
    // lab-demo starts the lab rover at (1, 0); its pictures are 1.5 m and more away.
    let driven_m = (tx - 1.0).hypot(ty);
    println!(
        "demo --json: {:.1} s wall, lab_rover believed ({bx:.2}, {by:.2}), truly ({tx:.2}, {ty:.2}), error {error_m:.3} m",
        started.elapsed().as_secs_f64()
    );
    assert!(driven_m > 1.0, "the real rover drove: {v}");
    assert!(error_m < 0.5, "believed against true: {error_m:.3} m, {v}");
    assert_eq!(rover["tasks_done"].as_u64(), Some(2), "both pictures: {v}");
    assert_eq!(v["tasks_done"].as_u64(), Some(4), "{v}");

    // The log: the real rover was dispatched to the approval task, its picture went
    // to the astronaut, the yes completed the task; planned and actual times are there.
    let out = Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args(["log", "summary", log.to_str().expect("utf-8")])
        .output()
        .expect("log summary runs");
    let summary = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{summary}");
    let _ = std::fs::remove_file(&log);
    let line = |needles: &[&str]| {
        summary
            .lines()
            .find(|l| needles.iter().all(|n| l.contains(n)))
            .unwrap_or_else(|| panic!("no event with {needles:?} in:\n{summary}"))
            .to_owned()
    };
    let time = |l: &str| -> f64 {
        l.split_whitespace()
            .next()
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("no time in {l}"))
    };
    let dispatched = line(&[
        "dispatched",
        "agent=lab_rover",
        "TAKE_PICTURE_APPROVAL",
        "planned_start_s=",
    ]);
    let asked = line(&[
        "approval_requested",
        "task=picture2",
        "astronaut=astronaut0",
        "image=",
    ]);
    assert!(
        !asked.contains("image=0"),
        "the rover's picture goes with the request: {asked}"
    );
    let answered = line(&["approval_answered", "task=picture2", "yes=true"]);
    let done = line(&["task_done", "task=picture2", "planned_end_s="]);
    assert!(
        time(&dispatched) <= time(&asked)
            && time(&asked) <= time(&answered)
            && time(&answered) <= time(&done),
        "in order: {dispatched} / {asked} / {answered} / {done}"
    );
}

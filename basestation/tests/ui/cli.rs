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
    let (ok, stdout, stderr) = run(&["demo", "--json", "--speedup", "40"], 60);
    assert!(ok, "{stderr}");
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).expect("a JSON last line");
    assert!(v["tasks_done"].as_u64().is_some_and(|n| n > 0), "{v}");
    assert!(
        !stdout.contains("UI:") && !stderr.contains("UI:"),
        "--json has no UI"
    );
    let (ok, stdout, stderr) = run(&["demo", "--ui", "off", "--speedup", "40"], 60);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("tasks done:") && !stdout.contains("UI:"),
        "{stdout}"
    );
}

//! `rover-fw path` as a user runs it: a map written by hand in the ROS
//! `map_server` format, the binary's stdout, stderr and exit status.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A 6 m x 4 m room at 5 cm: walls round the edge and a post at x = 3.0 m,
/// y = 1.0..2.0 m, written as `room.yaml` + `room.pgm` the way ROS's map_saver
/// writes them.
fn write_room(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rover-fw-path-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h) = (120usize, 80usize);
    let mut pgm = format!("P5\n# CREATOR: map_saver.cpp 0.050 m/pix\n{w} {h}\n255\n").into_bytes();
    for row in 0..h {
        let y = h - 1 - row;
        for x in 0..w {
            let wall = x == 0 || y == 0 || x == w - 1 || y == h - 1;
            let post = (60..62).contains(&x) && (20..40).contains(&y);
            pgm.push(if wall || post { 0 } else { 254 });
        }
    }
    std::fs::write(dir.join("room.pgm"), pgm).unwrap();
    std::fs::write(
        dir.join("room.yaml"),
        "image: room.pgm\nresolution: 0.050000\norigin: [0.000000, 0.000000, 0.000000]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n\n",
    )
    .unwrap();
    dir
}

fn rover_fw_path(map: &Path, start: &str, goal: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rover-fw"))
        .arg("path")
        .arg("--map")
        .arg(map)
        .args(["--start", start, "--goal", goal, "--json"])
        .output()
        .unwrap()
}

#[test]
fn prints_one_json_path_round_the_post_and_exits_zero() {
    let dir = write_room("ok");
    let out = rover_fw_path(&dir.join("room.yaml"), "1.5,1.5,0", "4.5,1.5");
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["partial"], false);
    let waypoints = v["waypoints"].as_array().unwrap();
    let last = waypoints.last().unwrap();
    assert!((last["x"].as_f64().unwrap() - 4.5).abs() < 1e-6, "{last}");
    // The post and its 20 cm margin span y = 0.8..2.2 m at x = 2.8..3.3 m: the
    // path leaves that band while it passes the post.
    let passing: Vec<f64> = waypoints
        .iter()
        .filter(|w| (2.8..3.3).contains(&w["x"].as_f64().unwrap()))
        .map(|w| w["y"].as_f64().unwrap())
        .collect();
    assert!(!passing.is_empty());
    assert!(
        passing.iter().all(|y| !(0.8..2.2).contains(y)),
        "{passing:?}"
    );
    assert!(v["closest_approach_m"].as_f64().unwrap() >= 0.2);
    assert!(v["elapsed_ms"].as_f64().unwrap() >= 0.0);
    assert!(v["length_m"].as_f64().unwrap() > 3.0);
}

#[test]
fn bad_input_is_one_error_line_and_a_failing_exit() {
    let dir = write_room("bad");
    let yaml = dir.join("room.yaml");
    let cases = [
        (yaml.clone(), "NaN,1.5,0", "4.5,1.5", "--start"),
        (yaml.clone(), "1.5,1.5,0", "4.5,x", "--goal"),
        (
            yaml.clone(),
            "3.05,1.5,0",
            "4.5,1.5",
            "start is on an obstacle",
        ),
        (
            dir.join("missing.yaml"),
            "1.5,1.5,0",
            "4.5,1.5",
            "missing.yaml",
        ),
    ];
    let outputs: Vec<Output> = cases
        .iter()
        .map(|(map, start, goal, _)| rover_fw_path(map, start, goal))
        .collect();
    std::fs::remove_dir_all(&dir).unwrap();
    for ((_, start, goal, says), out) in cases.iter().zip(outputs) {
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{start} -> {goal} succeeded");
        assert!(out.stdout.is_empty(), "{start} -> {goal}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with("rover-fw path: ") && stderr.contains(says),
            "{stderr}"
        );
    }
}

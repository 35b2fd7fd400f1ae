//! The closed-loop field test of thesis 7.2 against hal-sim on ptys, in real
//! time: `rover-fw navigate` with the built-in obstacle model, hal-sim's cameras,
//! solid objects and the collision count of its truth.
//!
//! The world: a goal 3.5 m ahead; a first set of obstacles across the way, taller
//! than the cameras, in view at the start; a second set 1 m behind it, inside
//! the first set's shadow from the start, so the cameras meet it only once the
//! rover has swung out round the first set. The objects' colours are ones the
//! shipped model finds (blue and green: it misses most red and yellow cells; the
//! model file states its recall).

use std::process::Command;

use hal_sim::{ObjectKind, ObstacleObject, World};
use rover_fw::app::navigate::run_navigate;
use rover_fw::config::Config;
use rover_fw::nav::Point;

use super::sim_rig::{self, Rig, SIM_CONFIG};

/// hal-sim's IMU answers from a thread of this process, beside the cameras it
/// renders: on a loaded two-core machine a reply can come later than a real
/// GX1's 100 ms, and five late ones in a row are a localisation fault. What
/// these tests measure (mapping, re-planning, collisions) does not depend on it.
const SIM_IMU_REPLY_MS: u32 = 500;

/// Where the goal is, start frame.
const GOAL: Point = Point::new(3.5, 0.0);

fn start(name: &str, world: World) -> Rig {
    sim_rig::start(&format!("nav-field-{name}"), world, 3)
}

/// A cup (upright cylinder) of `radius_m` and `height_m` at (`x`, `y`).
fn cup(x: f64, y: f64, radius_m: f64, height_m: f64, color: [u8; 3]) -> ObstacleObject {
    ObstacleObject {
        kind: ObjectKind::Cup,
        x,
        y,
        radius_m,
        height_m,
        color,
    }
}

const GREEN: [u8; 3] = [20, 180, 40];
const BLUE: [u8; 3] = [30, 60, 200];

/// The first set: four cups across the way at 1.5 m, 0.6 m tall (the cameras
/// are 0.45 m up, so nothing behind them shows over them).
fn first_set() -> Vec<ObstacleObject> {
    [-0.3, -0.1, 0.1, 0.3]
        .iter()
        .map(|&y| cup(1.5, y, 0.07, 0.6, GREEN))
        .collect()
}

/// The second set: seven low cups across the way at 2.5 m, 1.22 m wide: within
/// the first set's shadow from the start (about 1.3 m wide there), and across
/// the way round the first set that the start's plan takes (with the margin,
/// they close 0.9 m either side of the axis).
fn second_set() -> Vec<ObstacleObject> {
    (-3..=3)
        .map(|i| cup(2.5, 0.18 * f64::from(i), 0.07, 0.3, BLUE))
        .collect()
}

/// The sim config at the safe top speed (every stretch at it, so the traverse
/// fits in a test's time), a margin of 6 cells (the rover's half-diagonal is
/// 0.29 m), and a 0.25 m arrival tolerance.
fn config(rig: &Rig) -> Config {
    let mut config = rig.config_with_cameras();
    config.nav.goal.cruise_speed_mps = 0.12;
    config.nav.heading.bias_calibration_s = 0.5;
    config.imu.reply_timeout_ms = SIM_IMU_REPLY_MS;
    config.navigation.margin_cells = 6;
    config.navigation.unknown_speed_mps = 0.12;
    config.navigation.slow_speed_mps = 0.12;
    config.agent.arrival_tolerance_m = 0.25;
    // Round the second set and no wider: the traverse fits in the test's time.
    config.navigation.detour_m = 1.2;
    config
}

#[test]
fn navigate_replans_round_a_hidden_second_set_and_reaches_the_goal_without_a_collision() {
    let mut world = World::empty();
    world.objects = first_set();
    world.objects.extend(second_set());
    let rig = start("field", world);
    let report = run_navigate(&config(&rig), Some(&rig.dir), GOAL, None).expect("navigate runs");
    println!(
        "field test: {}",
        serde_json::to_string(&report).expect("report serialises")
    );
    assert!(report.reached, "{:?}", report.reason);
    assert_eq!(report.collisions, Some(0), "hal-sim counted collisions");
    assert_eq!(rig.sim.truth().collisions, 0, "and says so itself");
    let truth = report.truth.expect("the simulator serves the truth");
    let miss = (truth.x - GOAL.x).hypot(truth.y - GOAL.y);
    assert!(miss < 0.35, "truly {miss:.2} m from the goal: {truth:?}");
    // A re-plan once the rover was on its way round the first set, where the
    // second set comes into view: from the start it is hidden. (In the first
    // 0.35 m the plans change as the map of the first set fills in.)
    let on_the_way = report.replans_at.iter().filter(|[x, _]| *x > 0.35).count();
    assert!(
        on_the_way >= 1,
        "no re-plan on the way round the first set: {:?}",
        report.replans_at
    );
    assert_eq!(report.closest_approach_from, "truth");
    // The path keeps 6 cells (0.30 m) from every obstacle cell; the rover's
    // reference point so stays at least that less half a cell's diagonal from an
    // object's edge. Without re-planning (the second set met with the start's
    // plan) it passed at 0.24 m.
    let closest = report.closest_approach_m.expect("objects in the world");
    assert!(closest > 0.265, "closest approach {closest:.3} m");
    assert!(report.stop_sent);
}

#[test]
fn a_wall_across_the_way_is_reported_not_reached_with_the_reason_and_exit_status() {
    let mut world = World::empty();
    // Cups 0.3 m wide every 0.3 m, 6 m in all: past the planning window (1.5 m
    // beyond the rover and the goal) on both sides.
    world.objects = (0..21)
        .map(|i| cup(1.2, -3.0 + 0.3 * f64::from(i), 0.15, 0.3, BLUE))
        .collect();
    let rig = start("wall", world);
    let path = rig.dir.join("rover.toml");
    let config = format!(
        "{SIM_CONFIG}\n[camera]\nbackend = \"sim\"\npath = \"control.sock\"\n\
         [nav.goal]\ncruise_speed_mps = 0.12\n[nav.heading]\nbias_calibration_s = 0.5\n"
    )
    .replace("[navigation]\n", "[navigation]\nmargin_cells = 6\n")
    .replace(
        "[imu]\n",
        &format!("[imu]\nreply_timeout_ms = {SIM_IMU_REPLY_MS}\n"),
    );
    assert!(
        config.contains("reply_timeout_ms"),
        "the sim config has an [imu] table"
    );
    std::fs::write(&path, config).expect("config written");
    let started = std::time::Instant::now();
    let output = Command::new(env!("CARGO_BIN_EXE_rover-fw-under-test"))
        .args(["navigate", "--config"])
        .arg(&path)
        .arg("--device-dir")
        .arg(&rig.dir)
        .args(["--goal", "3.5,0"])
        .output()
        .expect("rover-fw runs");
    let took = started.elapsed();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    println!("wall: {line} after {took:?}");
    assert!(!output.status.success(), "exit status {:?}", output.status);
    let report: serde_json::Value = serde_json::from_str(line).expect("one JSON line");
    assert_eq!(report["reached"], serde_json::Value::Bool(false));
    let reason = report["reason"].as_str().unwrap_or_default();
    assert!(reason.contains("no path to the goal"), "{reason}");
    assert_eq!(report["collisions"], serde_json::json!(0));
    assert_eq!(rig.sim.truth().collisions, 0);
    let truth_x = report["truth"]["x"].as_f64().unwrap_or(f64::NAN);
    assert!(truth_x < 0.9, "stopped short of the wall: {truth_x}");
    assert!(took.as_secs() < 40, "gave up after {took:?}");
}

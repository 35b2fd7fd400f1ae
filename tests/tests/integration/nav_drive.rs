//! `rover-fw drive` end to end against hal-sim on ptys, in real time: the real
//! drivers at the real baud rates, the threaded loops on the system clock, the
//! truth from the simulator's control socket.
//!
//! Real time limits the paths to what fits in a test (about 20 s at the safe top
//! speed, 0.12 m/s); the full 2 m square and the half turn run in `nav_world`
//! against the same simulator physics on a simulated clock.

use std::time::{Duration, Instant};

use hal_sim::{Device, ServoEvent, StartPose, World};
use rover_fw::app::drive_command::run_drive;
use rover_fw::config::Config;
use rover_fw::nav::{Point, Pose};

use super::sim_rig::{self, Rig};

fn start(name: &str) -> Rig {
    start_in(name, World::default())
}

fn start_in(name: &str, world: World) -> Rig {
    sim_rig::start(&format!("nav-drive-{name}"), world, 5)
}

/// The sim config at the safe top speed, so a path fits in a test's time.
fn config(rig: &Rig) -> Config {
    let mut config = rig.config();
    config.nav.goal.cruise_speed_mps = 0.12;
    config.nav.heading.bias_calibration_s = 1.0;
    config
}

#[test]
fn drive_follows_a_turning_path_on_the_simulator_and_reports_believed_and_true_poses() {
    // Open ground: the built-in world's cup at (1.5, 0.3) stands on this path, and
    // hal-sim's objects are solid.
    let rig = start_in("turn", World::empty());
    let goals = [Point::new(1.0, 0.0), Point::new(1.8, 0.6)];
    let summary = run_drive(&config(&rig), Some(&rig.dir), &goals).expect("drive runs");
    let report = summary.report;
    assert!(report.reached, "{:?}", summary.outcome.failure);
    let truth = report.truth.expect("the simulator serves the truth");
    let sim_truth = rig.sim.truth();
    assert!((truth.x - sim_truth.x).abs() < 0.02 && (truth.y - sim_truth.y).abs() < 0.02);
    let error = (report.believed.x - truth.x).hypot(report.believed.y - truth.y);
    println!(
        "pty drive: believed {:?} true {:?} error {error:.3} m",
        report.believed, truth
    );
    // About 2 m of driving with one turn. Measured: 0.046 m, 2.3 cm per metre (the
    // simulated-clock runs of `nav_world` do 1.4-4.2 cm per metre on an open path).
    // The bound, 5 cm per metre, is twice that: real threads on a loaded machine.
    assert!(
        error < 0.10,
        "believed {:?} true {truth:?}",
        report.believed
    );
    assert!((truth.x - 1.8).hypot(truth.y - 0.6) < 0.2, "{truth:?}");
    for stats in &summary.outcome.status.loops {
        assert!(stats.cycles > 10, "{stats:?}");
        assert_eq!(stats.hardware_errors, 0, "{stats:?}");
        // Real threads on a shared machine: the mean period stays within 10 %.
        assert!(
            (stats.mean_period_s * stats.target_hz - 1.0).abs() < 0.1,
            "{stats:?}"
        );
    }
    let json = serde_json::to_value(report).expect("report serialises");
    assert!(json["believed"]["heading"].is_number() && json["truth"]["x"].is_number());
}

#[test]
fn without_a_control_socket_the_truth_is_null() {
    let rig = start("no-truth");
    let summary = run_drive(&config(&rig), None, &[Point::new(0.4, 0.0)]).expect("drive runs");
    assert!(summary.report.reached, "{:?}", summary.outcome.failure);
    assert_eq!(summary.report.truth, None);
    let json = serde_json::to_value(summary.report).expect("report serialises");
    assert!(json["truth"].is_null());
}

/// Drive servos (board 1, servos 1-6) inside the stop band, |p - 128| <= 10
/// (devices.md §1).
const DRIVE_STOP_BAND: std::ops::RangeInclusive<u8> = 118..=138;

/// The first instant in `events` (servo changes in the order they took effect) at
/// which every drive servo had last been set inside the stop band.
fn all_drive_wheels_stopped_at(events: &[ServoEvent]) -> Option<Instant> {
    let mut stopped = [false; 6];
    for event in events {
        if event.board == 1 && (1..=6).contains(&event.servo) {
            stopped[usize::from(event.servo - 1)] = DRIVE_STOP_BAND.contains(&event.position);
            if stopped.iter().all(|&s| s) {
                return Some(event.at);
            }
        }
    }
    None
}

#[test]
fn an_unplugged_imu_stops_the_wheels_within_the_failsafe_time_and_the_drive_says_why() {
    let rig = start("unplug");
    let config = config(&rig);
    // The failsafe's promise: `failsafe_after_errors` failed localisation cycles,
    // each at most one period or one IMU reply timeout (a hung-up port fails at
    // once, a silent one after the timeout), then the stop line to the SV203
    // (six servos at 9600 baud, under 0.1 s).
    let nav = &config.nav;
    let cycle_s = (1.0 / nav.localisation_hz).max(f64::from(config.imu.reply_timeout_ms) / 1e3);
    let promised_s = f64::from(nav.failsafe_after_errors) * cycle_s + 0.1;
    // Threads on a loaded two-core machine: half a second of scheduling slack.
    let allowed = Duration::from_secs_f64(promised_s + 0.5);
    let (summary, unplug) = std::thread::scope(|scope| {
        let unplugger = scope.spawn(|| {
            std::thread::sleep(Duration::from_secs(4));
            // Only the servo changes from here on count.
            let (_, cursor) = rig.sim.servo_events_since(u64::MAX);
            let truth = rig.sim.truth();
            let at = Instant::now();
            rig.sim.unplug(Device::Gx1);
            (at, cursor, truth)
        });
        let summary = run_drive(&config, Some(&rig.dir), &[Point::new(3.0, 0.0)]);
        (
            summary,
            unplugger.join().expect("the unplugging thread ran"),
        )
    });
    let (unplugged_at, cursor, truth_at_unplug) = unplug;
    let summary = summary.expect("drive runs");
    assert!(!summary.report.reached);
    let failure = summary
        .outcome
        .failure
        .map(|f| f.to_string())
        .unwrap_or_default();
    assert!(
        failure.contains("failsafe") && failure.contains("localisation"),
        "{failure}"
    );
    // The rover was driving when the IMU went.
    assert!(truth_at_unplug.speed_mps > 0.05, "{truth_at_unplug:?}");
    let (events, _) = rig.sim.servo_events_since(cursor);
    let stopped_at = all_drive_wheels_stopped_at(&events).expect("every drive wheel was stopped");
    let stop_time = stopped_at.duration_since(unplugged_at);
    println!("unplug: wheels stopped {stop_time:?} after the IMU went (allowed {allowed:?})");
    assert!(
        stop_time <= allowed,
        "wheels stopped {stop_time:?} after the unplug, the failsafe allows {allowed:?}"
    );
    // Every drive wheel is at its stop position once the drive returns.
    for servo in 1..=6 {
        let position = rig.sim.servo_position(1, servo).unwrap_or(0);
        assert!(
            DRIVE_STOP_BAND.contains(&position),
            "wheel {servo} at {position}"
        );
    }
    // Ground covered after the unplug: cruise speed for the allowed time, plus
    // the servos' slew down to stop.
    let truth = rig.sim.truth();
    let rolled = (truth.x - truth_at_unplug.x).hypot(truth.y - truth_at_unplug.y);
    let rolled_allowed = config.nav.goal.cruise_speed_mps * (allowed.as_secs_f64() + 0.2);
    assert!(
        rolled <= rolled_allowed,
        "rolled {rolled:.3} m after the unplug, allowed {rolled_allowed:.3} m"
    );
}

#[test]
fn the_truth_is_reported_in_the_start_frame_when_the_world_starts_elsewhere() {
    let start = StartPose {
        x: 3.0,
        y: -2.0,
        heading: 2.0,
    };
    let rig = start_in(
        "offset-start",
        World {
            start,
            ..World::default()
        },
    );
    let summary =
        run_drive(&config(&rig), Some(&rig.dir), &[Point::new(0.6, 0.2)]).expect("drive runs");
    let report = summary.report;
    assert!(report.reached, "{:?}", summary.outcome.failure);
    let truth = report.truth.expect("the simulator serves the truth");
    // The simulator's world-frame pose, seen from where the rover started.
    let world = rig.sim.truth();
    let origin = Pose {
        x: start.x,
        y: start.y,
        heading: start.heading,
    };
    let expected = Pose {
        x: world.x,
        y: world.y,
        heading: world.heading,
    }
    .relative_to(origin);
    assert!(
        (truth.x - expected.x).abs() < 0.02 && (truth.y - expected.y).abs() < 0.02,
        "{truth:?} vs {expected:?}"
    );
    // Believed and true now compare like for like.
    let error = (report.believed.x - truth.x).hypot(report.believed.y - truth.y);
    assert!(
        error < 0.05,
        "believed {:?} true {truth:?}",
        report.believed
    );
    let heading_error = (report.believed.heading - truth.heading).sin().abs();
    assert!(
        heading_error < 0.1,
        "believed {:?} true {truth:?}",
        report.believed
    );
}

//! The navigation stack closing the loop through hal-sim's world model (default
//! slip, gyro noise, residual bias and bias random walk, encoder quantisation, a
//! fixed servo-line latency), on a simulated clock.
//!
//! Bounds, from `cargo bench -p tests --bench nav_bench` over seeds 1-8 (square
//! and out-and-back): the final believed-vs-true position error was at most 6.4 cm
//! per metre travelled and the heading error at most 0.34 rad. The heading error
//! dominates: the simulator's gyro bias walks (0.0002 rad/s per root second, about
//! 0.1 rad of integrated heading after the square's two minutes) and indoors
//! nothing corrects it, as in the thesis (its figure 6.20 b). Slip along the
//! wheels makes dead reckoning over-count travel by a few per cent, which on a
//! closed path largely cancels. The bounds are about 1.3 times the worst measured
//! value: room for the random walk, while a regression in localisation (a lost
//! wheel, a wrong sign, a broken integration rule) fails them.

use rover_fw::app::drive::DriveReport;
use rover_fw::config::NavConfig;
use rover_fw::config::nav::LevelQuantiser;
use rover_fw::nav::Point;
use rover_fw::nav::goal::GoalMode;
use tests::nav_world::{drive_in, drive_in_world, out_and_back, square};

/// Largest believed-vs-true final position error accepted, per metre travelled.
const POSITION_ERROR_PER_METRE: f64 = 0.08;
/// Largest believed-vs-true final heading error accepted, radians.
const HEADING_ERROR_RAD: f64 = 0.45;
/// Largest RMS distance of the true track from the square's edges, metres.
const CROSS_TRACK_RMS_M: f64 = 0.35;

#[test]
fn the_rover_drives_the_two_metre_square_and_reaches_every_corner() {
    let run = drive_in_world(&NavConfig::default(), &square(), 1);
    let status = &run.outcome.status;
    assert!(run.outcome.reached, "{:?}", run.outcome.failure);
    assert_eq!(status.mode, GoalMode::Arrived);
    assert_eq!((status.reached_required, status.required_total), (4, 4));
    let travelled = run.travelled_m();
    println!(
        "square: believed {:?} true {:?} error {:.3} m over {:.2} m, heading error {:.3} rad",
        run.outcome.believed,
        run.truth,
        run.position_error_m(),
        travelled,
        run.heading_error_rad()
    );
    assert!(run.position_error_m() < POSITION_ERROR_PER_METRE * travelled);
    assert!(run.heading_error_rad() < HEADING_ERROR_RAD);
    // Corners at the 0.45 m minimum radius take the rover off the square's
    // edges (0.27 m RMS at worst over the benchmark's seeds).
    let cross_track = run.cross_track_rms_m(&square());
    assert!(cross_track < CROSS_TRACK_RMS_M, "{cross_track}");
}

#[test]
fn dithering_tracks_a_speed_between_two_levels_better_than_nearest_level_control() {
    let rms = |quantiser| {
        let mut config = NavConfig::default();
        config.speed.quantiser = quantiser;
        config.goal.cruise_speed_mps = 0.05;
        let run = drive_in_world(&config, &[Point::new(2.0, 0.0)], 4);
        assert!(run.outcome.reached, "{:?}", run.outcome.failure);
        run.speed_rms_error(0.05, 5.0, 40.0)
    };
    let nearest = rms(LevelQuantiser::Nearest);
    let dither = rms(LevelQuantiser::Dither);
    println!("speed RMS error at 0.05 m/s: nearest {nearest:.4} m/s, dither {dither:.4} m/s");
    assert!(dither < nearest, "dither {dither} vs nearest {nearest}");
}

#[test]
fn the_rover_completes_a_path_with_a_half_turn() {
    let run = drive_in_world(&NavConfig::default(), &out_and_back(), 2);
    assert!(run.outcome.reached, "{:?}", run.outcome.failure);
    assert_eq!(run.outcome.status.reached_required, 2);
    // Coming back, the rover faces roughly -x: it really turned round.
    assert!(
        run.truth.heading.abs() > 0.9 * std::f64::consts::PI,
        "{:?}",
        run.truth
    );
    let travelled = run.travelled_m();
    println!(
        "out and back: believed {:?} true {:?} error {:.3} m over {:.2} m, heading error {:.3} rad",
        run.outcome.believed,
        run.truth,
        run.position_error_m(),
        travelled,
        run.heading_error_rad()
    );
    assert!(run.position_error_m() < POSITION_ERROR_PER_METRE * travelled);
    assert!(run.heading_error_rad() < HEADING_ERROR_RAD);
}

#[test]
fn every_loop_keeps_its_rate_and_reports_no_overruns_on_the_simulated_clock() {
    let run = drive_in_world(
        &NavConfig::default(),
        &[rover_fw::nav::Point::new(1.0, 0.5)],
        3,
    );
    assert!(run.outcome.reached, "{:?}", run.outcome.failure);
    let loops = &run.outcome.status.loops;
    assert_eq!(loops.len(), 3);
    for stats in loops {
        assert!(
            (stats.mean_period_s * stats.target_hz - 1.0).abs() < 1e-6,
            "{stats:?}"
        );
        assert_eq!(stats.hardware_errors, 0, "{stats:?}");
        assert_eq!(stats.overruns, 0, "{stats:?}");
    }
}

#[test]
fn a_stuck_wheel_encoder_shows_up_in_the_status_and_the_drive_report() {
    let mut world = hal_sim::World::default();
    // Middle right (wheel 5) gives no pulses: a stuck encoder.
    world.encoders.dead = vec![5];
    let run = drive_in(&world, &NavConfig::default(), &[Point::new(1.0, 0.0)], 6);
    assert!(run.outcome.reached, "{:?}", run.outcome.failure);
    let status = &run.outcome.status;
    assert_eq!(
        status.excluded_wheels,
        [false, false, false, false, true, false]
    );
    let counts = status.exclusion_counts;
    // Left out for most of the 20 Hz steps of a 1 m drive at 0.08 m/s.
    assert!(counts[4] > 100, "{counts:?}");
    assert!(
        counts
            .iter()
            .enumerate()
            .all(|(i, &n)| i == 4 || n < counts[4] / 10),
        "{counts:?}"
    );
    let report = DriveReport::new(&run.outcome, None);
    let json = serde_json::to_value(report).expect("report serialises");
    assert_eq!(json["excluded_wheels"][4], serde_json::Value::Bool(true));
    assert_eq!(json["exclusion_counts"][4].as_u64(), Some(counts[4]));
}

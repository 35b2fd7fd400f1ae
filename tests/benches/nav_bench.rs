//! Navigation benchmark over several seeds in hal-sim's world model (default
//! slip): cross-track error against the planned path, final believed-vs-true
//! position error per metre travelled, speed tracking with the thesis's plain P
//! control against level dithering, and CPU time per loop cycle.
//!
//! Run with `cargo bench -p tests --bench nav_bench` (release build).

use rover_fw::config::NavConfig;
use rover_fw::config::nav::LevelQuantiser;
use rover_fw::nav::Point;
use tests::nav_world::{WorldRun, drive_in, drive_in_world, out_and_back, square};

const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

fn max(values: &[f64]) -> f64 {
    values.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

fn paths() {
    println!(
        "path            seed  reached  travelled_m  cross_track_rms_m  final_err_m  err_per_m  heading_err_rad"
    );
    for (name, goals) in [("square 2x2", square()), ("out and back", out_and_back())] {
        let (mut cross, mut per_metre, mut heading) = (Vec::new(), Vec::new(), Vec::new());
        for seed in SEEDS {
            let run = drive_in_world(&NavConfig::default(), &goals, seed);
            let travelled = run.travelled_m();
            let row = (
                run.cross_track_rms_m(&goals),
                run.position_error_m(),
                run.heading_error_rad(),
            );
            println!(
                "{name:<14} {seed:>5}  {:>7}  {travelled:>11.2}  {:>17.3}  {:>11.3}  {:>9.4}  {:>15.3}",
                run.outcome.reached,
                row.0,
                row.1,
                row.1 / travelled,
                row.2
            );
            cross.push(row.0);
            per_metre.push(row.1 / travelled);
            heading.push(row.2);
        }
        println!(
            "{name:<14}  mean cross-track RMS {:.3} m (max {:.3}), error per metre {:.4} (max {:.4}), heading error {:.3} rad (max {:.3})\n",
            mean(&cross),
            max(&cross),
            mean(&per_metre),
            max(&per_metre),
            mean(&heading),
            max(&heading)
        );
    }
}

fn straight_run(quantiser: LevelQuantiser, target: f64, seed: u64) -> WorldRun {
    let mut config = NavConfig::default();
    config.speed.quantiser = quantiser;
    config.goal.cruise_speed_mps = target;
    // Open ground: the built-in world's beacon ball stands on (3, 0), and hal-sim's
    // objects are solid.
    drive_in(
        &hal_sim::World::empty(),
        &config,
        &[Point::new(3.0, 0.0)],
        seed,
    )
}

fn speed_tracking() {
    println!(
        "speed tracking: RMS of the 1 s mean true speed minus the target, straight 3 m, after 5 s"
    );
    println!("target_mps  quantiser  mean_rms_mps  max_rms_mps");
    for target in [0.05, 0.07, 0.08] {
        for quantiser in [LevelQuantiser::Nearest, LevelQuantiser::Dither] {
            let errors: Vec<f64> = SEEDS
                .map(|seed| {
                    let run = straight_run(quantiser, target, seed);
                    // Calibration (2 s) plus start-up; stop before the final approach.
                    let until = 2.0 + 3.0 / target - 2.0;
                    run.speed_rms_error(target, 5.0, until)
                })
                .collect();
            println!(
                "{target:>10.3}  {:>9}  {:>12.4}  {:>11.4}",
                format!("{quantiser:?}"),
                mean(&errors),
                max(&errors)
            );
        }
    }
    println!();
}

fn cpu_per_cycle() {
    let run = drive_in_world(&NavConfig::default(), &square(), 1);
    println!(
        "CPU time per cycle (wall clock inside the loop body, square run, seed 1; the localisation"
    );
    println!(
        "loop also advances the simulated world, whichever loop touches it first at an instant pays it)"
    );
    for stats in &run.outcome.status.loops {
        println!(
            "{:<13} {:>6} cycles  mean {:>7.2} us  max {:>7.2} us",
            stats.name,
            stats.cycles,
            stats.total_work_s / stats.cycles.max(1) as f64 * 1e6,
            stats.max_work_s * 1e6
        );
    }
}

/// The control cycle's algorithms alone (position controller, speed controller,
/// Ackermann), without hardware, timed over many calls.
fn control_algorithms_cpu() {
    use rover_fw::nav::Pose;
    use rover_fw::nav::ackermann::Ackermann;
    use rover_fw::nav::position_control::PositionController;
    use rover_fw::nav::speed_control::{SpeedController, SpeedInput};
    let config = NavConfig::default();
    let ackermann = Ackermann::new(&config.geometry);
    let position = PositionController::new(&config.position, &config.geometry);
    let mut speed = SpeedController::new(&config.speed, ackermann.clone());
    let n = 200_000;
    let start = std::time::Instant::now();
    let mut sink = 0.0;
    for i in 0..n {
        let pose = Pose {
            x: 0.001 * f64::from(i % 1000),
            y: 0.0,
            heading: 0.1,
        };
        let turn = position.step(pose, Point::new(2.0, 1.0));
        let output = speed.step(
            0.1,
            SpeedInput {
                desired_mps: 0.08,
                measured_mps: 0.07,
                curvature: turn.curvature,
            },
        );
        sink +=
            ackermann.steering_angles_rad(turn.curvature)[0] + f64::from(output.levels[0].get());
    }
    let per_cycle = start.elapsed().as_secs_f64() / f64::from(n) * 1e9;
    println!(
        "control algorithms alone: {per_cycle:.0} ns per cycle over {n} cycles (checksum {sink:.1})"
    );
}

fn main() {
    paths();
    speed_tracking();
    cpu_per_cycle();
    control_algorithms_cpu();
}

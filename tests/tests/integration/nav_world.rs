//! The navigation stack closing the loop through hal-sim's world model (default
//! slip, gyro noise, residual bias and bias random walk, encoder quantisation, a
//! fixed servo-line latency), on a simulated clock.
//!
//! Localisation is bounded per path over seeds 1-8 (the `nav_bench` seeds): the
//! mean and the worst seed's final believed-vs-true position error per metre
//! travelled, heading error and cross-track RMS, each against what this code
//! measured (the table below) times a stated margin. One seed alone would let a
//! regression of several times through: seed to seed the figures spread by ten
//! times, because the simulator's gyro bias walks (0.0002 rad/s per root second)
//! and indoors nothing corrects it, as in the thesis (its figure 6.20 b).
//!
//! Slip along the wheels makes dead reckoning over-count travel by a few per
//! cent. On a closed path that cancels: the believed and true paths are the
//! same shape at two sizes, both ending at the start, so a scale error of the
//! odometry is invisible there. The open L path is what catches it.

use rover_fw::app::drive::DriveReport;
use rover_fw::config::NavConfig;
use rover_fw::config::nav::LevelQuantiser;
use rover_fw::nav::Point;
use rover_fw::nav::goal::GoalMode;
use tests::nav_world::{
    HardwareCosts, WorldRun, drive_in, drive_in_world, drive_with_costs, open_l, out_and_back,
    square,
};

/// The seeds each path is driven with.
const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;
/// Margin over the measured mean and worst seed for the position and heading
/// errors, which ride on the gyro's random walk.
const ERROR_MARGIN: f64 = 1.5;
/// Margin over the measured cross-track RMS, which the seeds barely move (the
/// corners at the 0.45 m minimum radius set it).
const CROSS_TRACK_MARGIN: f64 = 1.2;

/// Mean and worst seed of one figure.
#[derive(Debug, Clone, Copy)]
struct Spread {
    mean: f64,
    worst: f64,
}

impl Spread {
    fn of(values: &[f64]) -> Self {
        Spread {
            mean: values.iter().sum::<f64>() / values.len() as f64,
            worst: values.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// What this code measured on one path over [`SEEDS`].
struct Measured {
    /// Final position error per metre travelled.
    per_metre: Spread,
    /// Final heading error, radians.
    heading_rad: Spread,
    /// RMS distance of the true track from the path, metres.
    cross_track_m: Spread,
}

/// Measured on the 2 m square.
const SQUARE: Measured = Measured {
    per_metre: Spread {
        mean: 0.0182,
        worst: 0.0638,
    },
    heading_rad: Spread {
        mean: 0.098,
        worst: 0.357,
    },
    cross_track_m: Spread {
        mean: 0.247,
        worst: 0.264,
    },
};

/// Measured out 2 m and back (the half turn at the far end sets the cross-track).
const OUT_AND_BACK: Measured = Measured {
    per_metre: Spread {
        mean: 0.0132,
        worst: 0.0366,
    },
    heading_rad: Spread {
        mean: 0.042,
        worst: 0.159,
    },
    cross_track_m: Spread {
        mean: 0.437,
        worst: 0.446,
    },
};

/// Measured on the open L; a 5 % odometry scale error gives 0.060 mean and 0.075
/// worst error per metre here.
const OPEN_L: Measured = Measured {
    per_metre: Spread {
        mean: 0.0258,
        worst: 0.0419,
    },
    heading_rad: Spread {
        mean: 0.030,
        worst: 0.079,
    },
    cross_track_m: Spread {
        mean: 0.216,
        worst: 0.227,
    },
};

/// Drives `goals` with every seed; checks each run arrived.
fn figures(name: &str, goals: &[Point]) -> Measured {
    let runs: Vec<WorldRun> = SEEDS
        .map(|seed| {
            let run = drive_in_world(&NavConfig::default(), goals, seed);
            assert!(
                run.outcome.reached,
                "{name}, seed {seed}: {:?}",
                run.outcome.failure
            );
            run
        })
        .collect();
    let per_metre: Vec<f64> = runs
        .iter()
        .map(|r| r.position_error_m() / r.travelled_m())
        .collect();
    let heading: Vec<f64> = runs.iter().map(WorldRun::heading_error_rad).collect();
    let cross: Vec<f64> = runs.iter().map(|r| r.cross_track_rms_m(goals)).collect();
    println!("{name}: error per metre {per_metre:.4?}");
    println!("{name}: heading error {heading:.3?} rad, cross-track {cross:.3?} m");
    Measured {
        per_metre: Spread::of(&per_metre),
        heading_rad: Spread::of(&heading),
        cross_track_m: Spread::of(&cross),
    }
}

/// Checks every figure of `got` against `measured` times its margin.
fn assert_near(name: &str, got: &Measured, measured: &Measured) {
    let rows = [
        (
            "error per metre",
            got.per_metre,
            measured.per_metre,
            ERROR_MARGIN,
        ),
        (
            "heading error",
            got.heading_rad,
            measured.heading_rad,
            ERROR_MARGIN,
        ),
        (
            "cross-track RMS",
            got.cross_track_m,
            measured.cross_track_m,
            CROSS_TRACK_MARGIN,
        ),
    ];
    for (what, got, measured, margin) in rows {
        println!(
            "{name}: {what} mean {:.4} (bound {:.4}), worst {:.4} (bound {:.4})",
            got.mean,
            margin * measured.mean,
            got.worst,
            margin * measured.worst
        );
        assert!(
            got.mean <= margin * measured.mean,
            "{name}: mean {what} {:.4}, measured {:.4}, bound {margin} times that",
            got.mean,
            measured.mean
        );
        assert!(
            got.worst <= margin * measured.worst,
            "{name}: worst {what} {:.4}, measured {:.4}, bound {margin} times that",
            got.worst,
            measured.worst
        );
    }
}

#[test]
fn the_rover_drives_the_two_metre_square_and_reaches_every_corner() {
    let run = drive_in_world(&NavConfig::default(), &square(), 1);
    let status = &run.outcome.status;
    assert!(run.outcome.reached, "{:?}", run.outcome.failure);
    assert_eq!(status.mode, GoalMode::Arrived);
    assert_eq!((status.reached_required, status.required_total), (4, 4));
}

#[test]
fn localisation_on_the_square_stays_near_its_measured_error_over_eight_seeds() {
    assert_near("square", &figures("square", &square()), &SQUARE);
}

#[test]
fn localisation_on_the_half_turn_stays_near_its_measured_error_over_eight_seeds() {
    assert_near(
        "out and back",
        &figures("out and back", &out_and_back()),
        &OUT_AND_BACK,
    );
}

#[test]
fn localisation_on_an_open_path_stays_near_its_measured_error_over_eight_seeds() {
    assert_near("open L", &figures("open L", &open_l()), &OPEN_L);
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
}

#[test]
fn every_loop_keeps_its_rate_without_overruns_while_its_hardware_calls_take_their_line_time() {
    let run = drive_with_costs(
        &hal_sim::World::empty(),
        &NavConfig::default(),
        &[Point::new(1.0, 0.5)],
        3,
        HardwareCosts::LINES,
    );
    assert!(run.outcome.reached, "{:?}", run.outcome.failure);
    let loops = &run.outcome.status.loops;
    assert_eq!(loops.len(), 3);
    for stats in loops {
        assert!(stats.cycles > 100, "{stats:?}");
        // Each cycle is scheduled from the last one's due time, not from the end
        // of its body: 2.2 ms of hardware time per localisation cycle would
        // otherwise stretch its 50 ms period by 4 %.
        assert!(
            (stats.mean_period_s * stats.target_hz - 1.0).abs() < 1e-3,
            "{stats:?}"
        );
        assert_eq!(stats.hardware_errors, 0, "{stats:?}");
        assert_eq!(stats.overruns, 0, "{stats:?}");
    }
}

#[test]
fn an_imu_poll_longer_than_the_localisation_period_shows_as_overruns() {
    // 60 ms per poll against the 50 ms period: every localisation cycle overruns.
    let costs = HardwareCosts {
        imu_read: std::time::Duration::from_millis(60),
        ..HardwareCosts::LINES
    };
    let run = drive_with_costs(
        &hal_sim::World::empty(),
        &NavConfig::default(),
        &[Point::new(0.5, 0.0)],
        3,
        costs,
    );
    let localisation = &run.outcome.status.loops[0];
    assert_eq!(localisation.name, "localisation");
    assert!(localisation.cycles > 20, "{localisation:?}");
    assert!(
        localisation.overruns + 1 >= localisation.cycles,
        "{localisation:?}"
    );
    assert!(localisation.mean_period_s >= 0.06, "{localisation:?}");
}

#[test]
fn a_stuck_wheel_encoder_shows_up_in_the_status_and_the_drive_report() {
    let mut world = hal_sim::World::empty();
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

//! Closed-loop host tests: the whole stack on the lockstep runner against the test
//! plant, on a simulated clock.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::drivers::sv203::SpeedLevel;

use super::clock::{Clock, ManualClock};
use super::hardware::DriveCommand;
use super::hardware::{DriveActuator, HardwareError, ImuSource, WheelOdometry};
use super::shared::{LoopStats, NavStatus, Shared};
use super::stack::NavStack;
use super::tasks::NavLoop;
use super::test_plant::{Plant, PlantActuator, PlantConfig, PlantImu, PlantOdometry};
use crate::config::nav::{LevelQuantiser, NavConfig};
use crate::nav::ackermann::Wheel;
use crate::nav::dead_reckoning::all_wheels;
use crate::nav::goal::{GoalMode, Plan};
use crate::nav::heading::{ImuSample, wrap_angle};
use crate::nav::pose::{Point, Pose};
use crate::runtime::drive_path::{RunMode, drive_path};

struct Run {
    status: NavStatus,
    truth: Pose,
    stats: Vec<LoopStats>,
    plant: Arc<Mutex<Plant>>,
}

/// Simulated time each hardware call holds the loop that makes it.
#[derive(Debug, Clone, Copy)]
struct Costs {
    imu: Duration,
    odometry: Duration,
    actuator: Duration,
}

/// Hardware that answers at once: the clock moves only when a loop sleeps.
const NO_COSTS: Costs = Costs {
    imu: Duration::ZERO,
    odometry: Duration::ZERO,
    actuator: Duration::ZERO,
};

/// The rover's lines: a 3DM-GX1 0x31 poll at 115200 baud (1 byte out, 23 back),
/// the counter board's port reads, a servo command into the serial buffer.
const LINE_COSTS: Costs = Costs {
    imu: Duration::from_micros(2_100),
    odometry: Duration::from_micros(100),
    actuator: Duration::from_micros(500),
};

/// A hardware call that takes `cost` of simulated time before it answers, so a
/// loop body advances the manual clock and can overrun.
struct Costly<T> {
    inner: T,
    clock: Arc<ManualClock>,
    cost: Duration,
}

impl<T> Costly<T> {
    fn new(inner: T, clock: &Arc<ManualClock>, cost: Duration) -> Self {
        Self {
            inner,
            clock: Arc::clone(clock),
            cost,
        }
    }
}

impl<T: ImuSource> ImuSource for Costly<T> {
    fn read(&mut self) -> Result<ImuSample, HardwareError> {
        self.clock.advance(self.cost);
        self.inner.read()
    }
}

impl<T: WheelOdometry> WheelOdometry for Costly<T> {
    fn read_travel(&mut self) -> Result<[Option<f64>; 6], HardwareError> {
        self.clock.advance(self.cost);
        self.inner.read_travel()
    }
}

impl<T: DriveActuator> DriveActuator for Costly<T> {
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
        self.clock.advance(self.cost);
        self.inner.apply(command)
    }

    fn stop_all(&mut self) -> Result<(), HardwareError> {
        self.clock.advance(self.cost);
        self.inner.stop_all()
    }
}

fn drive(config: &NavConfig, plant_config: PlantConfig, goals: &[Point], limit_s: f64) -> Run {
    drive_costing(config, plant_config, goals, limit_s, NO_COSTS)
}

fn drive_costing(
    config: &NavConfig,
    plant_config: PlantConfig,
    goals: &[Point],
    limit_s: f64,
    costs: Costs,
) -> Run {
    let clock = Arc::new(ManualClock::new());
    let plant = Plant::new(plant_config, Arc::clone(&clock));
    let mut stack = NavStack::new(
        config,
        Pose::default(),
        Costly::new(PlantImu(Arc::clone(&plant)), &clock, costs.imu),
        Costly::new(PlantOdometry(Arc::clone(&plant)), &clock, costs.odometry),
        Costly::new(PlantActuator(Arc::clone(&plant)), &clock, costs.actuator),
    );
    let speed = config.goal.cruise_speed_mps;
    stack.shared.publish_plan(Plan::through(
        Point::default(),
        goals,
        config.goal.waypoint_spacing_m,
        speed,
    ));
    let limit = Duration::from_secs_f64(limit_s);
    let stats = stack
        .loops
        .run_lockstep(clock.as_ref(), &stack.shared, |shared: &Shared, now| {
            now > limit
                || shared.state().mode == GoalMode::Arrived
                || shared.failsafe().is_triggered()
        });
    let truth = plant.lock().map(|p| p.truth).unwrap_or_default();
    Run {
        status: stack.shared.status(),
        truth,
        stats,
        plant,
    }
}

fn square() -> Vec<Point> {
    vec![
        Point::new(2.0, 0.0),
        Point::new(2.0, 2.0),
        Point::new(0.0, 2.0),
        Point::new(0.0, 0.0),
    ]
}

#[test]
fn the_stack_drives_a_two_metre_square_and_reaches_every_corner() {
    let run = drive(
        &NavConfig::default(),
        PlantConfig::default(),
        &square(),
        300.0,
    );
    assert_eq!(run.status.mode, GoalMode::Arrived);
    assert_eq!(
        (run.status.reached_required, run.status.required_total),
        (4, 4)
    );
    // Without slip, belief and truth differ only by encoder quantisation and the
    // integration rule: a few centimetres after 8 m.
    let error = run.status.pose.position().distance_to(run.truth.position());
    assert!(
        error < 0.05,
        "believed {:?} true {:?}",
        run.status.pose,
        run.truth
    );
    assert!(wrap_angle(run.status.pose.heading - run.truth.heading).abs() < 0.02);
    assert!(
        run.truth.position().distance_to(Point::default()) < 0.15,
        "{:?}",
        run.truth
    );
}

#[test]
fn the_loops_keep_their_rates_without_overruns_while_their_hardware_calls_take_time() {
    let run = drive_costing(
        &NavConfig::default(),
        PlantConfig::default(),
        &[Point::new(1.0, 0.0)],
        60.0,
        LINE_COSTS,
    );
    assert_eq!(run.status.loops.len(), 3);
    for stats in &run.stats {
        assert!(stats.cycles > 100, "{stats:?}");
        // Scheduled from the previous due time, not from the end of the body:
        // the localisation cycle's 2.2 ms would otherwise stretch 50 ms by 4 %.
        assert!(
            (stats.mean_period_s * stats.target_hz - 1.0).abs() < 1e-3,
            "{stats:?}"
        );
        assert_eq!(stats.overruns, 0, "{stats:?}");
    }
    // Checked after the loops: an overrunning loop stops the rover short.
    assert_eq!(run.status.mode, GoalMode::Arrived);
}

#[test]
fn an_imu_poll_longer_than_the_localisation_period_is_counted_as_an_overrun() {
    let costs = Costs {
        imu: Duration::from_millis(60),
        ..LINE_COSTS
    };
    let run = drive_costing(
        &NavConfig::default(),
        PlantConfig::default(),
        &[Point::new(0.5, 0.0)],
        10.0,
        costs,
    );
    let localisation = &run.stats[0];
    assert_eq!(localisation.name, "localisation");
    assert!(localisation.cycles > 20, "{localisation:?}");
    // The first cycle has no period to compare; every later one overran.
    assert_eq!(
        localisation.overruns + 1,
        localisation.cycles,
        "{localisation:?}"
    );
}

#[test]
fn a_slipping_rover_overestimates_its_travel_by_the_slip() {
    let plant = PlantConfig {
        ground_over_rim: 0.9,
        ..PlantConfig::default()
    };
    let run = drive(&NavConfig::default(), plant, &[Point::new(2.0, 0.0)], 120.0);
    assert_eq!(run.status.mode, GoalMode::Arrived);
    // Dead reckoning believes the encoders: the true travel is 10 % short.
    assert!(
        (run.truth.x - 0.9 * run.status.pose.x).abs() < 0.03,
        "{:?} {:?}",
        run.truth,
        run.status.pose
    );
}

#[test]
fn a_stuck_encoder_is_left_out_and_the_path_still_closes() {
    let plant = PlantConfig {
        stuck_encoder: Some(Wheel::RearRight),
        ..PlantConfig::default()
    };
    let run = drive(&NavConfig::default(), plant, &square(), 300.0);
    assert_eq!(run.status.mode, GoalMode::Arrived);
    let error = run.status.pose.position().distance_to(run.truth.position());
    assert!(
        error < 0.06,
        "believed {:?} true {:?}",
        run.status.pose,
        run.truth
    );
}

#[test]
fn a_path_with_a_half_turn_is_completed() {
    let goals = [Point::new(2.0, 0.0), Point::new(0.0, 0.0)];
    let run = drive(&NavConfig::default(), PlantConfig::default(), &goals, 300.0);
    assert_eq!(run.status.mode, GoalMode::Arrived);
    assert!(
        run.truth.position().distance_to(Point::default()) < 0.15,
        "{:?}",
        run.truth
    );
    // The heading is continuous: turning round is at least pi of it.
    assert!(
        run.truth.heading.abs() > 0.9 * std::f64::consts::PI,
        "turned round: {:?}",
        run.truth
    );
}

struct FailingImu;

impl ImuSource for FailingImu {
    fn read(&mut self) -> Result<ImuSample, HardwareError> {
        Err("imu timed out".into())
    }
}

#[test]
fn repeated_hardware_errors_trigger_the_failsafe_and_stop_every_wheel() {
    let clock = Arc::new(ManualClock::new());
    let plant = Plant::new(PlantConfig::default(), Arc::clone(&clock));
    let config = NavConfig::default();
    let mut stack = NavStack::new(
        &config,
        Pose::default(),
        FailingImu,
        PlantOdometry(Arc::clone(&plant)),
        PlantActuator(Arc::clone(&plant)),
    );
    stack.shared.publish_plan(Plan::through(
        Point::default(),
        &[Point::new(1.0, 0.0)],
        0.15,
        0.08,
    ));
    let stats = stack
        .loops
        .run_lockstep(clock.as_ref(), &stack.shared, |_, now| {
            now > Duration::from_secs(5)
        });
    let reason = stack
        .shared
        .failsafe()
        .reason()
        .map(|r| r.to_string())
        .unwrap_or_default();
    assert!(
        reason.contains("localisation") && reason.contains("imu timed out"),
        "{reason}"
    );
    assert_eq!(stats[0].hardware_errors, stats[0].cycles);
    let commands = plant.lock().map(|p| p.commands.clone()).unwrap_or_default();
    let last = commands.last().map(|(_, c)| c.wheel_levels);
    assert_eq!(last, Some([SpeedLevel::STOP; 6]));
}

/// Drives the plant 1 m ahead with `odometry` until the failsafe fires (or 10 s);
/// returns the clock, the plant, the failsafe's reason and the believed pose.
fn drive_1m_until_failsafe<O: WheelOdometry + 'static>(
    odometry: O,
) -> (Arc<ManualClock>, Arc<Mutex<Plant>>, String, Pose) {
    let clock = Arc::new(ManualClock::new());
    let plant = Plant::new(PlantConfig::default(), Arc::clone(&clock));
    let config = NavConfig::default();
    let mut stack = NavStack::new(
        &config,
        Pose::default(),
        PlantImu(Arc::clone(&plant)),
        odometry,
        PlantActuator(Arc::clone(&plant)),
    );
    let plan = Plan::through(Point::default(), &[Point::new(1.0, 0.0)], 0.15, 0.08);
    stack.shared.publish_plan(plan);
    stack
        .loops
        .run_lockstep(clock.as_ref(), &stack.shared, |shared, now| {
            now > Duration::from_secs(10) || shared.failsafe().is_triggered()
        });
    let reason = stack
        .shared
        .failsafe()
        .reason()
        .map(|r| r.to_string())
        .unwrap_or_default();
    (clock, plant, reason, stack.shared.status().pose)
}

struct NoEncoders;

impl WheelOdometry for NoEncoders {
    fn read_travel(&mut self) -> Result<[Option<f64>; 6], HardwareError> {
        Ok([None; 6])
    }
}

#[test]
fn driving_with_no_working_encoder_triggers_the_failsafe() {
    let (clock, plant, reason, _) = drive_1m_until_failsafe(NoEncoders);
    assert!(reason.contains("no wheel encoder"), "{reason}");
    assert!(
        clock.now() < Duration::from_secs(2),
        "stopped after {:?}",
        clock.now()
    );
    let last = plant
        .lock()
        .ok()
        .and_then(|p| p.commands.last().map(|(_, c)| c.wheel_levels));
    assert_eq!(last, Some([SpeedLevel::STOP; 6]));
}

/// A counter board that lost power: every wheel reads zero travel, as if stopped.
struct FrozenCounters;

impl WheelOdometry for FrozenCounters {
    fn read_travel(&mut self) -> Result<[Option<f64>; 6], HardwareError> {
        Ok(all_wheels(0.0))
    }
}

#[test]
fn encoders_that_stop_counting_while_the_wheels_are_driven_trigger_the_failsafe() {
    let (clock, plant, reason, believed) = drive_1m_until_failsafe(FrozenCounters);
    assert!(
        reason.contains("encoders measured 0.000 m") && reason.contains("counter board"),
        "{reason}"
    );
    let stopped_at = clock.now().as_secs_f64();
    assert!(
        (1.5..2.0).contains(&stopped_at),
        "stopped after {stopped_at} s"
    );
    let (commands, truth) = plant
        .lock()
        .map(|p| (p.commands.clone(), p.truth))
        .unwrap_or_default();
    assert!(
        commands
            .iter()
            .any(|(_, c)| c.wheel_levels != [SpeedLevel::STOP; 6])
    );
    assert_eq!(
        commands.last().map(|(_, c)| c.wheel_levels),
        Some([SpeedLevel::STOP; 6])
    );
    // The rover really drove while it believed it stood still.
    assert!(truth.x > 0.05, "{truth:?}");
    assert_eq!(believed.x, 0.0);
}

struct SlowLoop(Arc<ManualClock>);

impl NavLoop for SlowLoop {
    fn name(&self) -> &'static str {
        "slow"
    }

    fn cycle(&mut self, _dt_s: f64, _shared: &Shared) -> Result<(), HardwareError> {
        self.0.advance(Duration::from_millis(120));
        Ok(())
    }
}

#[test]
fn an_overrunning_loop_is_counted_and_runs_with_the_longer_period() {
    let clock = Arc::new(ManualClock::new());
    let plant = Plant::new(PlantConfig::default(), Arc::clone(&clock));
    let shared = Shared::new(super::shared::Failsafe::new(Arc::new(Mutex::new(
        PlantActuator(plant),
    ))));
    let mut loops = super::runner::NavLoops::new();
    loops.add(Box::new(SlowLoop(Arc::clone(&clock))), 20.0, 5);
    let stats = loops.run_lockstep(clock.as_ref(), &shared, |_, now| {
        now >= Duration::from_secs(3)
    });
    let slow = &stats[0];
    assert_eq!(slow.cycles, 25);
    assert_eq!(slow.overruns, 24);
    assert!((slow.mean_period_s - 0.12).abs() < 1e-9, "{slow:?}");
    assert!(clock.now() >= Duration::from_secs(3));
}

/// RMS of the true speed over each control period against `target`, after 3 s.
fn speed_rms(quantiser: LevelQuantiser, target: f64) -> f64 {
    let mut config = NavConfig::default();
    config.speed.quantiser = quantiser;
    config.goal.cruise_speed_mps = target;
    let run = drive(
        &config,
        PlantConfig::default(),
        &[Point::new(20.0, 0.0)],
        25.0,
    );
    let commands = run
        .plant
        .lock()
        .map(|p| p.commands.clone())
        .unwrap_or_default();
    let speeds: Vec<f64> = commands
        .iter()
        .filter(|(t, _)| t.as_secs_f64() > 3.0)
        .map(|(_, c)| {
            c.wheel_levels
                .iter()
                .map(|l| f64::from(l.get()) * 0.02)
                .sum::<f64>()
                / 6.0
        })
        .collect();
    // Error of the 1 s running mean: what the rover's motion actually shows.
    let window = 10;
    let errors: Vec<f64> = speeds
        .windows(window)
        .map(|w| w.iter().sum::<f64>() / window as f64 - target)
        .collect();
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

#[test]
fn dithering_tracks_a_speed_between_levels_better_than_nearest_level_control() {
    let nearest = speed_rms(LevelQuantiser::Nearest, 0.05);
    let dither = speed_rms(LevelQuantiser::Dither, 0.05);
    assert!(dither < nearest, "dither {dither} vs nearest {nearest}");
    assert!(dither < 0.004, "dither {dither}");
}

#[test]
fn the_final_pose_is_taken_after_the_stopped_wheels_have_run_down() {
    let clock = Arc::new(ManualClock::new());
    // The stop reaches the wheels a quarter of a second after it is sent: at
    // 0.08 m/s the rover rolls on for 2 cm.
    let plant_config = PlantConfig {
        command_latency: Duration::from_millis(250),
        ..PlantConfig::default()
    };
    let plant = Plant::new(plant_config, Arc::clone(&clock));
    let outcome = drive_path(
        &NavConfig::default(),
        PlantImu(Arc::clone(&plant)),
        PlantOdometry(Arc::clone(&plant)),
        PlantActuator(Arc::clone(&plant)),
        &[Point::new(1.0, 0.0)],
        Arc::clone(&clock) as Arc<dyn Clock>,
        RunMode::Lockstep,
    )
    .expect("drive runs");
    assert!(outcome.reached, "{:?}", outcome.failure);
    clock.advance(Duration::from_secs(2));
    let mut plant = plant.lock().unwrap_or_else(|p| p.into_inner());
    let truth = plant.truth_now();
    assert_eq!(
        plant.commands.last().map(|(_, c)| *c),
        Some(DriveCommand::STOP)
    );
    // Within a few encoder counts (1.9 mm each) of where the rover came to rest.
    let error = outcome.believed.position().distance_to(truth.position());
    assert!(
        error < 0.006,
        "believed {:?} true {truth:?}: {error:.4} m",
        outcome.believed
    );
}

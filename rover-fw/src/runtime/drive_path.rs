//! Drives a path with the navigation stack until it is done: the standstill gyro
//! calibration, the time limit, the loops (threaded or lockstep) and the stop at
//! the end, independent of which hardware (real drivers or fakes) sits behind the
//! traits. `rover-fw drive` (`crate::app::drive_command`) runs it on the real
//! drivers; host tests run it on a simulated plant.

use std::sync::Arc;
use std::time::Duration;

use crate::config::NavConfig;
use crate::nav::goal::{GoalMode, Plan};
use crate::nav::pose::{Point, Pose};
use crate::runtime::clock::Clock;
use crate::runtime::hardware::{DriveActuator, HardwareError, ImuSource, WheelOdometry};
use crate::runtime::shared::{FailsafeReason, NavStatus, Shared};
use crate::runtime::stack::NavStack;

/// Why a path could not be driven at all.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriveError {
    /// The IMU failed during the standstill gyro-bias calibration.
    #[error("gyro bias calibration failed: {0}")]
    Calibration(HardwareError),
}

/// How long localisation keeps running after the wheels were stopped at the
/// end of a drive, before the final pose is taken: the stop needs the servo line
/// (about 60 ms for ten servos at 9600 baud) and the servos' slew (about 70 ms
/// from cruise), and the counters see the wheels run down only after that.
pub const STOP_SETTLE: Duration = Duration::from_millis(400);

/// Time allowed for a path: three times its length at cruise speed (turns and
/// loops around unreachable points), plus a minute.
pub fn time_limit(config: &NavConfig, start: Point, goals: &[Point]) -> Duration {
    let mut length = 0.0;
    let mut from = start;
    for &goal in goals {
        length += from.distance_to(goal);
        from = goal;
    }
    Duration::from_secs_f64(3.0 * length / config.goal.cruise_speed_mps + 60.0)
}

/// Measures the gyro yaw-rate bias (IMU axes) at standstill: the mean rate over
/// `config.heading.bias_calibration_s`, sampled at the localisation rate.
pub fn calibrate_gyro_bias<I: ImuSource>(
    imu: &mut I,
    clock: &dyn Clock,
    config: &NavConfig,
) -> Result<f64, DriveError> {
    let period = Duration::from_secs_f64(1.0 / config.localisation_hz);
    let samples = (config.heading.bias_calibration_s * config.localisation_hz).round() as u32;
    let mut sum = 0.0;
    let mut due = clock.now();
    for _ in 0..samples {
        clock.sleep_until(due);
        sum += imu.read().map_err(DriveError::Calibration)?.yaw_rate_rps;
        due += period;
    }
    Ok(if samples == 0 {
        config.heading.gyro_bias_rps
    } else {
        sum / f64::from(samples)
    })
}

/// How the loops are run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunMode {
    /// One thread per loop on a real clock (the rover).
    Threads,
    /// All loops on the calling thread in time order (deterministic on a
    /// simulated clock).
    Lockstep,
}

/// How a drive ended.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveOutcome {
    /// Every waypoint was reached.
    pub reached: bool,
    /// Why not, when not.
    pub failure: Option<DriveFailure>,
    /// Final believed pose.
    pub believed: Pose,
    /// Final status snapshot, with the loops' timing.
    pub status: NavStatus,
    /// The measured gyro bias, rad/s, IMU axes.
    pub gyro_bias_rps: f64,
}

/// Drives through `goals` from the origin, stopping the wheels at the end.
pub fn drive_path<I, O, A>(
    config: &NavConfig,
    mut imu: I,
    odometry: O,
    actuator: A,
    goals: &[Point],
    clock: Arc<dyn Clock>,
    mode: RunMode,
) -> Result<DriveOutcome, DriveError>
where
    I: ImuSource + 'static,
    O: WheelOdometry + 'static,
    A: DriveActuator + 'static,
{
    let mut config = config.clone();
    if config.heading.bias_calibration_s > 0.0 {
        config.heading.gyro_bias_rps = calibrate_gyro_bias(&mut imu, clock.as_ref(), &config)?;
        tracing::info!(
            bias_rps = config.heading.gyro_bias_rps,
            "gyro bias measured at standstill"
        );
    }
    let start = Pose::default();
    let limit = clock.now() + time_limit(&config, start.position(), goals);
    let stack = NavStack::new(&config, start, imu, odometry, actuator);
    let plan = Plan::through(
        start.position(),
        goals,
        config.goal.waypoint_spacing_m,
        config.goal.cruise_speed_mps,
    );
    stack.shared.publish_plan(plan);
    let shared = Arc::clone(&stack.shared);
    let done = |shared: &Shared, now: Duration| {
        now > limit || shared.state().mode == GoalMode::Arrived || shared.failsafe().is_triggered()
    };
    // The end of the path, a timeout or a failure: in every case the wheels stop
    // first, and the loops run on for STOP_SETTLE so that localisation counts
    // what the wheels still roll; only then are the poses taken.
    let mut halted_at = None;
    let finished = move |shared: &Shared, now: Duration| match halted_at {
        None => {
            if done(shared, now) {
                shared.failsafe().halt();
                halted_at = Some(now);
            }
            false
        }
        Some(at) => now >= at + STOP_SETTLE,
    };
    match mode {
        RunMode::Threads => {
            let mut finished = finished;
            let stop_clock = Arc::clone(&clock);
            stack.loops.run_threaded(
                clock,
                Arc::clone(&shared),
                Duration::from_millis(20),
                move |s| finished(s, stop_clock.now()),
            );
        }
        RunMode::Lockstep => {
            let mut loops = stack.loops;
            loops.run_lockstep(clock.as_ref(), &shared, finished);
        }
    }
    shared.failsafe().stop_now();
    let status = shared.status();
    let reached = status.mode == GoalMode::Arrived && status.failsafe.is_none();
    let failure = (!reached).then(|| failure_reason(&status, &shared));
    Ok(DriveOutcome {
        reached,
        failure,
        believed: status.pose,
        status,
        gyro_bias_rps: config.heading.gyro_bias_rps,
    })
}

/// Why a drive did not complete its path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DriveFailure {
    /// The failsafe stopped the rover.
    #[error("stopped by the failsafe: {0}")]
    Failsafe(FailsafeReason),
    /// The path's time limit ran out first.
    #[error("time limit reached with {reached} of {total} waypoints done; driving to {target:?}")]
    TimeLimit {
        /// Required waypoints reached.
        reached: usize,
        /// Required waypoints in the path.
        total: usize,
        /// The waypoint being driven to.
        target: Option<Point>,
    },
}

fn failure_reason(status: &NavStatus, shared: &Shared) -> DriveFailure {
    if let Some(reason) = &status.failsafe {
        return DriveFailure::Failsafe(reason.clone());
    }
    DriveFailure::TimeLimit {
        reached: status.reached_required,
        total: status.required_total,
        target: shared.state().target.map(|w| w.point),
    }
}

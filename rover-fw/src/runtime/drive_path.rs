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
use crate::runtime::shared::{FailsafeReason, NavStatus, Shared, StopRecord};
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

/// Sets `config`'s gyro bias to the one measured now at standstill, when the config
/// asks for a measurement (`heading.bias_calibration_s` above 0).
pub fn measure_gyro_bias<I: ImuSource>(
    imu: &mut I,
    clock: &dyn Clock,
    config: &mut NavConfig,
) -> Result<(), DriveError> {
    if config.heading.bias_calibration_s > 0.0 {
        config.heading.gyro_bias_rps = calibrate_gyro_bias(imu, clock, config)?;
        tracing::info!(
            bias_rps = config.heading.gyro_bias_rps,
            "gyro bias measured at standstill"
        );
    }
    Ok(())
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
    measure_gyro_bias(&mut imu, clock.as_ref(), &mut config)?;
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
    // The last word on the wheels: one more stop, unless one already went out
    // after the hold (the record stays true either way).
    if !shared.failsafe().retry_stop() {
        shared.failsafe().stop_now();
    }
    let status = shared.status();
    let reached =
        status.mode == GoalMode::Arrived && status.failsafe.is_none() && status.stop.is_sent();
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
    /// The failsafe fired, but its stop never reached the servo boards: they keep
    /// their last targets, so the rover may still be driving.
    #[error("the failsafe fired ({reason}) but {stop}")]
    StopNotSent {
        /// Why the failsafe fired.
        reason: FailsafeReason,
        /// What became of its stop.
        stop: StopRecord,
    },
    /// The drive ended, but the stop at its end never reached the servo boards.
    #[error("the drive ended but {0}")]
    EndStopNotSent(StopRecord),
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
    let stop_sent = status.stop.is_sent();
    match (&status.failsafe, stop_sent) {
        (Some(reason), true) => return DriveFailure::Failsafe(reason.clone()),
        (Some(reason), false) => {
            return DriveFailure::StopNotSent {
                reason: reason.clone(),
                stop: status.stop.clone(),
            };
        }
        (None, false) => return DriveFailure::EndStopNotSent(status.stop.clone()),
        (None, true) => {}
    }
    DriveFailure::TimeLimit {
        reached: status.reached_required,
        total: status.required_total,
        target: shared.state().target.map(|w| w.point),
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::runtime::clock::ManualClock;
    use crate::runtime::hardware::DriveCommand;
    use crate::runtime::test_plant::{Plant, PlantActuator, PlantConfig, PlantImu, PlantOdometry};

    /// The plant's servo line, which the test can cut: the boards keep their last
    /// targets then, as the SV203 does (issue 16 #13).
    struct CuttableLine {
        plant: PlantActuator,
        cut: Arc<AtomicBool>,
    }

    impl DriveActuator for CuttableLine {
        fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
            if self.cut.load(Ordering::Acquire) {
                return Err("sv203: serial port is gone".into());
            }
            self.plant.apply(command)
        }

        fn stop_all(&mut self) -> Result<(), HardwareError> {
            if self.cut.load(Ordering::Acquire) {
                return Err("sv203: serial port is gone".into());
            }
            self.plant.stop_all()
        }
    }

    fn drive_with_cut_line(restore_after: Option<Duration>) -> (DriveOutcome, Arc<Mutex<Plant>>) {
        let mut config = NavConfig::default();
        config.heading.bias_calibration_s = 0.0;
        let clock = Arc::new(ManualClock::new());
        let plant = Plant::new(PlantConfig::default(), Arc::clone(&clock));
        let cut = Arc::new(AtomicBool::new(false));
        // The line dies 3 s into the drive (the odometry read is the loops' clock).
        struct CutAt {
            odometry: PlantOdometry,
            clock: Arc<ManualClock>,
            cut: Arc<AtomicBool>,
            restore_after: Option<Duration>,
        }
        impl WheelOdometry for CutAt {
            fn read_travel(
                &mut self,
            ) -> Result<[Option<f64>; crate::nav::ackermann::WHEEL_COUNT], HardwareError>
            {
                let now = self.clock.now();
                let cut_from = Duration::from_secs(3);
                let restored = self
                    .restore_after
                    .is_some_and(|after| now >= cut_from + after);
                self.cut
                    .store(now >= cut_from && !restored, Ordering::Release);
                self.odometry.read_travel()
            }
        }
        let odometry = CutAt {
            odometry: PlantOdometry(Arc::clone(&plant)),
            clock: Arc::clone(&clock),
            cut: Arc::clone(&cut),
            restore_after,
        };
        let line = CuttableLine {
            plant: PlantActuator(Arc::clone(&plant)),
            cut,
        };
        let outcome = drive_path(
            &config,
            PlantImu(Arc::clone(&plant)),
            odometry,
            line,
            &[Point::new(5.0, 0.0)],
            clock,
            RunMode::Lockstep,
        )
        .expect("the drive runs");
        (outcome, plant)
    }

    #[test]
    fn a_failsafe_whose_stop_cannot_be_sent_says_so_and_the_rover_is_not_reported_stopped() {
        let (outcome, plant) = drive_with_cut_line(None);
        let failure = outcome.failure.expect("the drive failed");
        let text = failure.to_string();
        assert!(
            matches!(failure, DriveFailure::StopNotSent { .. }),
            "{failure:?}"
        );
        assert!(
            text.contains("could not be sent") && !text.starts_with("stopped by"),
            "{text}"
        );
        assert!(!outcome.status.stop.is_sent());
        // The truth the record must match: the boards kept their driving targets.
        let mut plant = plant.lock().unwrap();
        let last = plant.commands.last().map(|(_, c)| *c).expect("commands");
        assert_ne!(last.wheel_levels, DriveCommand::STOP.wheel_levels);
        assert!(plant.truth_now().x > 0.3, "the rover kept driving");
    }

    #[test]
    fn a_stop_that_gets_through_once_the_line_is_back_is_recorded_as_sent() {
        let (outcome, plant) = drive_with_cut_line(Some(Duration::from_millis(500)));
        let failure = outcome.failure.expect("the drive failed");
        assert!(matches!(failure, DriveFailure::Failsafe(_)), "{failure:?}");
        assert!(
            matches!(outcome.status.stop, StopRecord::Sent { attempts } if attempts > 1),
            "{:?}",
            outcome.status.stop
        );
        let plant = plant.lock().unwrap();
        let last = plant.commands.last().map(|(_, c)| *c).expect("commands");
        assert_eq!(last.wheel_levels, DriveCommand::STOP.wheel_levels);
    }
}

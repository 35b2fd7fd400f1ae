//! The three navigation loops' bodies (thesis section 6.6.3): thin tasks around
//! the algorithm structs, reading and writing the shared state.

use std::sync::{Arc, Mutex};

use super::hardware::{DriveActuator, DriveCommand, HardwareError, ImuSource, WheelOdometry};
use super::shared::{Failsafe, FailsafeReason, Shared};
use crate::config::nav::NavConfig;
use crate::nav::ackermann::{Ackermann, Curvature, WHEEL_COUNT, Wheel};
use crate::nav::dead_reckoning::{DeadReckoning, OdometryInput};
use crate::nav::encoder_stall::EncoderStall;
use crate::nav::goal::{GoalManager, GoalMode, GoalRules};
use crate::nav::heading::HeadingEstimator;
use crate::nav::pose::Pose;
use crate::nav::position_control::PositionController;
use crate::nav::speed_control::{SpeedController, SpeedInput};

/// One loop's work, run once per period by a runner.
pub trait NavLoop: Send {
    /// Loop name, for statistics and traces.
    fn name(&self) -> &'static str;

    /// One cycle, `dt_s` after the previous one started.
    fn cycle(&mut self, dt_s: f64, shared: &Shared) -> Result<(), HardwareError>;
}

/// A localisation cycle that could not place the rover, beyond a failed read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LocalisationError {
    /// Every encoder is left out while the wheels are driven: dead reckoning is
    /// blind.
    #[error("no wheel encoder is working while driving - check the counter board and its wiring")]
    NoWorkingEncoder,
}

/// Localisation (thesis: 20 Hz): heading first, then dead reckoning.
pub struct LocalisationLoop<I, O> {
    imu: I,
    odometry: O,
    heading: HeadingEstimator,
    reckoning: DeadReckoning,
    stall: EncoderStall,
    /// Time since the last successful update: a failed read defers its interval
    /// to the next cycle instead of losing it.
    pending_dt_s: f64,
    /// Wheel travel read in a cycle whose heading step failed: the counters
    /// report travel since their previous read, so it would be lost otherwise.
    pending_travel_m: Option<[Option<f64>; WHEEL_COUNT]>,
}

impl<I: ImuSource, O: WheelOdometry> LocalisationLoop<I, O> {
    /// Localisation from `start` using `imu` and `odometry`.
    pub fn new(config: &NavConfig, start: Pose, imu: I, odometry: O) -> Self {
        let ackermann = Ackermann::new(&config.geometry);
        Self {
            imu,
            odometry,
            heading: HeadingEstimator::new(&config.heading),
            reckoning: DeadReckoning::new(start, &config.odometry, ackermann),
            stall: EncoderStall::new(&config.odometry),
            pending_dt_s: 0.0,
            pending_travel_m: None,
        }
    }
}

impl<I: ImuSource, O: WheelOdometry> NavLoop for LocalisationLoop<I, O> {
    fn name(&self) -> &'static str {
        "localisation"
    }

    fn cycle(&mut self, dt_s: f64, shared: &Shared) -> Result<(), HardwareError> {
        self.pending_dt_s += dt_s;
        let imu = self.imu.read()?;
        let read = self.odometry.read_travel()?;
        let travel = match self.pending_travel_m.take() {
            Some(earlier) => add_travel(earlier, read),
            None => read,
        };
        let heading = match self.heading.step(self.pending_dt_s, imu) {
            Ok(heading) => heading,
            Err(err) => {
                // Nothing is consumed: the interval and the travel wait for the
                // next cycle (a failed heading step changes nothing).
                self.pending_travel_m = Some(travel);
                return Err(err.into());
            }
        };
        let dt = std::mem::take(&mut self.pending_dt_s);
        let (curvature, direction) = {
            let state = shared.state();
            (state.curvature, state.direction)
        };
        let input = OdometryInput {
            wheel_travel_m: travel,
            direction,
            curvature,
        };
        let step = self.reckoning.step(dt, heading.heading_rad, input);
        let was_excluded = {
            let mut state = shared.state();
            state.pose = step.pose;
            state.odometer_m += step.distance_m;
            state.exclusion_counts = self.reckoning.exclusion_counts();
            std::mem::replace(&mut state.excluded_wheels, step.excluded)
        };
        log_exclusion_changes(was_excluded, step.excluded);
        if let Some(stall) = self.stall.step(dt, direction != 0.0, step.distance_m) {
            // Every encoder reading zero looks like standing still, not like a
            // failed read: only the time spent driving without travel shows it.
            shared
                .failsafe()
                .trigger(FailsafeReason::EncoderStall(stall));
        }
        if step.working_wheels == 0 && direction != 0.0 {
            // Driving blind: counted like a failed read, so the failsafe stops the
            // rover when it persists.
            return Err(LocalisationError::NoWorkingEncoder.into());
        }
        Ok(())
    }
}

/// Traces every wheel that dead reckoning starts or stops leaving out: a wheel
/// that keeps coming and going is a loose encoder or a slipping tyre.
fn log_exclusion_changes(before: [bool; WHEEL_COUNT], now: [bool; WHEEL_COUNT]) {
    for ((wheel, was), is) in Wheel::ALL.iter().zip(before).zip(now) {
        match (was, is) {
            (false, true) => tracing::warn!(
                ?wheel,
                "dead reckoning: leaving the wheel out, its encoder disagrees with the others"
            ),
            (true, false) => tracing::info!(
                ?wheel,
                "dead reckoning: the wheel agrees with the others again and is used"
            ),
            _ => {}
        }
    }
}

/// Travel over two reads, per wheel; a wheel missing from either is left out.
fn add_travel(
    a: [Option<f64>; WHEEL_COUNT],
    b: [Option<f64>; WHEEL_COUNT],
) -> [Option<f64>; WHEEL_COUNT] {
    std::array::from_fn(|i| Some(a[i]? + b[i]?))
}

/// Goal management (thesis: 20 Hz).
pub struct GoalLoop {
    goals: GoalManager,
}

impl GoalLoop {
    /// Goal management with the configured rules.
    pub fn new(config: &NavConfig) -> Self {
        let rules = GoalRules {
            reach_radius_m: config.goal.reach_radius_m,
            skip_when_next_closer: config.goal.skip_when_next_closer,
            skip_unreachable: config.goal.skip_unreachable,
            lookahead_m: config.goal.lookahead_m,
        };
        let reachability = PositionController::new(&config.position, &config.geometry);
        Self {
            goals: GoalManager::new(rules, reachability),
        }
    }
}

impl NavLoop for GoalLoop {
    fn name(&self) -> &'static str {
        "goal"
    }

    fn cycle(&mut self, _dt_s: f64, shared: &Shared) -> Result<(), HardwareError> {
        let mut state = shared.state();
        if let Some(plan) = state.new_plan.take() {
            tracing::info!(
                waypoints = plan.waypoints.len(),
                "goal management: new plan"
            );
            self.goals.set_plan(plan);
        }
        let output = self.goals.step(state.pose);
        if output.mode != state.mode {
            tracing::info!(mode = ?output.mode, pose = ?state.pose, "goal management: mode change");
        }
        state.target = output.target;
        state.desired_speed_mps = output.desired_speed_mps;
        state.mode = output.mode;
        state.reached_required = self.goals.reached_required();
        state.skipped = self.goals.skipped();
        Ok(())
    }
}

/// Control (thesis: 10 Hz): steering from the position controller, wheel levels
/// from the speed controller.
pub struct ControlLoop<A> {
    actuator: Arc<Mutex<A>>,
    position: PositionController,
    speed: SpeedController,
    ackermann: Ackermann,
    last_odometer_m: Option<f64>,
}

impl<A: DriveActuator> ControlLoop<A> {
    /// Control through `actuator` (shared with the failsafe).
    pub fn new(config: &NavConfig, actuator: Arc<Mutex<A>>) -> Self {
        let ackermann = Ackermann::new(&config.geometry);
        Self {
            actuator,
            position: PositionController::new(&config.position, &config.geometry),
            speed: SpeedController::new(&config.speed, ackermann.clone()),
            ackermann,
            last_odometer_m: None,
        }
    }

    /// Sends `command` unless the failsafe has latched. The latch is checked
    /// under the actuator lock, which the failsafe takes to stop the wheels only
    /// after latching: either this sees the latch, or the failsafe's stop comes
    /// after this command. A cycle that started before the failsafe fired can
    /// therefore never restart the wheels after its stop.
    fn send(&self, command: &DriveCommand, failsafe: &Failsafe) -> Result<(), HardwareError> {
        let mut actuator = self
            .actuator
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if failsafe.holds_wheels() && *command != DriveCommand::STOP {
            tracing::debug!("control: failsafe latched, command dropped");
            return Ok(());
        }
        actuator.apply(command)
    }

    /// This cycle's steering and wheel levels, published to the shared state.
    fn next_command(&mut self, dt_s: f64, shared: &Shared) -> DriveCommand {
        let (pose, target, desired, mode, odometer) = {
            let s = shared.state();
            (s.pose, s.target, s.desired_speed_mps, s.mode, s.odometer_m)
        };
        let travelled = self
            .last_odometer_m
            .replace(odometer)
            .map_or(0.0, |last| (odometer - last).abs());
        let measured = if dt_s > 0.0 { travelled / dt_s } else { 0.0 };
        let (curvature, desired) = match (mode, target) {
            (GoalMode::Driving, Some(target)) => {
                let turn = self.position.step(pose, target.point);
                // Unreachable (inside the tightest circle): drive straight until it
                // leaves the circle, rather than orbit it at the minimum radius.
                (
                    if turn.reachable {
                        turn.curvature
                    } else {
                        Curvature::STRAIGHT
                    },
                    desired,
                )
            }
            _ => (Curvature::STRAIGHT, 0.0),
        };
        let output = self.speed.step(
            dt_s,
            SpeedInput {
                desired_mps: desired,
                measured_mps: measured,
                curvature,
            },
        );
        let command = DriveCommand {
            wheel_levels: output.levels,
            steering_rad: self.ackermann.steering_angles_rad(curvature),
        };
        {
            let mut state = shared.state();
            state.curvature = self.ackermann.clamp(curvature);
            // 0 for a zero command (`signum` would say +1): dead reckoning keeps
            // the last direction while the wheels coast, and "driving" checks mean
            // a non-zero command.
            state.direction = if output.command_levels == 0.0 {
                0.0
            } else {
                output.command_levels.signum()
            };
            state.speed_mps = output.filtered_mps;
        }
        command
    }
}

impl<A: DriveActuator> NavLoop for ControlLoop<A> {
    fn name(&self) -> &'static str {
        "control"
    }

    fn cycle(&mut self, dt_s: f64, shared: &Shared) -> Result<(), HardwareError> {
        if shared.failsafe().holds_wheels() {
            // The wheels were stopped: dead reckoning counts what they still
            // roll in the last commanded direction, and no stall is looked for.
            shared.state().direction = 0.0;
            // A stop the line did not carry leaves the boards on their last
            // targets: it goes again every cycle until one gets through.
            shared.failsafe().retry_stop();
            return Ok(());
        }
        let command = self.next_command(dt_s, shared);
        self.send(&command, shared.failsafe())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nav::HeadingSource;
    use crate::nav::dead_reckoning::all_wheels;
    use crate::nav::goal::Waypoint;
    use crate::nav::heading::ImuSample;
    use crate::nav::pose::Point;

    /// Servo boards that record every command they are sent.
    #[derive(Clone, Default)]
    struct Recorder(Arc<Mutex<Vec<DriveCommand>>>);

    impl DriveActuator for Recorder {
        fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
            self.0
                .lock()
                .map_err(|_| "recorder poisoned")?
                .push(*command);
            Ok(())
        }

        fn stop_all(&mut self) -> Result<(), HardwareError> {
            self.apply(&DriveCommand::STOP)
        }
    }

    impl Recorder {
        fn commands(&self) -> Vec<DriveCommand> {
            self.0.lock().map(|c| c.clone()).unwrap_or_default()
        }
    }

    /// An IMU at rest.
    struct StillImu;

    impl ImuSource for StillImu {
        fn read(&mut self) -> Result<ImuSample, HardwareError> {
            Ok(ImuSample {
                yaw_rate_rps: 0.0,
                stabilised_yaw_rad: Some(0.0),
            })
        }
    }

    /// Encoders reporting whatever travel the test sets, on every wheel.
    #[derive(Clone, Default)]
    struct SetOdometry(Arc<Mutex<f64>>);

    impl SetOdometry {
        fn set(&self, travel_m: f64) {
            if let Ok(mut travel) = self.0.lock() {
                *travel = travel_m;
            }
        }
    }

    impl WheelOdometry for SetOdometry {
        fn read_travel(&mut self) -> Result<[Option<f64>; WHEEL_COUNT], HardwareError> {
            Ok(all_wheels(*self.0.lock().map_err(|_| "odometry poisoned")?))
        }
    }

    fn rig() -> (Recorder, Arc<Mutex<Recorder>>, Arc<Shared>) {
        let recorder = Recorder::default();
        let actuator = Arc::new(Mutex::new(recorder.clone()));
        let shared = Shared::new(Failsafe::new(Arc::clone(&actuator)));
        (recorder, actuator, shared)
    }

    /// Goal management's output: drive towards (1, 0) at `speed_mps`, or stop.
    fn drive_at(shared: &Shared, speed_mps: f64) {
        let mut state = shared.state();
        if speed_mps == 0.0 {
            state.mode = GoalMode::Arrived;
            state.target = None;
        } else {
            state.mode = GoalMode::Driving;
            state.target = Some(Waypoint {
                point: Point::new(1.0, 0.0),
                speed_mps,
                required: true,
            });
        }
        state.desired_speed_mps = speed_mps;
    }

    #[test]
    fn a_zero_command_publishes_direction_zero() {
        let (_, actuator, shared) = rig();
        let mut control = ControlLoop::new(&NavConfig::default(), actuator);
        control.cycle(0.1, &shared).expect("idle cycle");
        assert_eq!(shared.state().direction, 0.0, "idle");
        drive_at(&shared, 0.08);
        control.cycle(0.1, &shared).expect("driving cycle");
        assert_eq!(shared.state().direction, 1.0, "driving forward");
        drive_at(&shared, 0.0);
        control.cycle(0.1, &shared).expect("stopping cycle");
        assert_eq!(shared.state().direction, 0.0, "stopped");
    }

    #[test]
    fn wheels_coasting_after_a_reverse_stop_still_count_backwards() {
        let config = NavConfig::default();
        let (_, actuator, shared) = rig();
        let odometry = SetOdometry::default();
        let mut control = ControlLoop::new(&config, actuator);
        let mut localisation =
            LocalisationLoop::new(&config, Pose::default(), StillImu, odometry.clone());
        drive_at(&shared, -0.08);
        control.cycle(0.1, &shared).expect("reversing");
        odometry.set(0.004);
        localisation.cycle(0.05, &shared).expect("localised");
        drive_at(&shared, 0.0);
        control.cycle(0.1, &shared).expect("stopping");
        odometry.set(0.001);
        localisation.cycle(0.05, &shared).expect("localised");
        let x = shared.state().pose.x;
        assert!((x + 0.005).abs() < 1e-12, "x = {x}");
    }

    #[test]
    fn a_cycle_under_way_when_the_failsafe_fires_cannot_restart_the_wheels() {
        let (recorder, actuator, shared) = rig();
        let mut control = ControlLoop::new(&NavConfig::default(), actuator);
        drive_at(&shared, 0.08);
        // The cycle has passed its failsafe check and computed a driving command
        // when another loop triggers the failsafe, which stops every wheel ...
        let command = control.next_command(0.1, &shared);
        assert_ne!(command.wheel_levels, DriveCommand::STOP.wheel_levels);
        shared.failsafe().trigger(FailsafeReason::HardwareErrors {
            loop_name: "localisation",
            count: 5,
            last: "imu timed out".into(),
        });
        // ... and then the cycle sends: the command must not reach the wheels.
        control
            .send(&command, shared.failsafe())
            .expect("a dropped command is not an error");
        assert_eq!(recorder.commands(), vec![DriveCommand::STOP]);
        // A stop still goes through.
        control
            .send(&DriveCommand::STOP, shared.failsafe())
            .expect("stop sent");
        assert_eq!(recorder.commands().len(), 2);
    }

    /// An outdoor IMU whose first reading lacks the stabilised yaw.
    struct YawLateImu {
        reads: u32,
    }

    impl ImuSource for YawLateImu {
        fn read(&mut self) -> Result<ImuSample, HardwareError> {
            self.reads += 1;
            Ok(ImuSample {
                yaw_rate_rps: 0.0,
                stabilised_yaw_rad: (self.reads > 1).then_some(0.0),
            })
        }
    }

    #[test]
    fn travel_read_in_a_cycle_whose_heading_step_fails_is_not_lost() {
        let mut config = NavConfig::default();
        config.heading.source = HeadingSource::StabilisedYaw;
        let (_, _, shared) = rig();
        let odometry = SetOdometry::default();
        odometry.set(0.004);
        let imu = YawLateImu { reads: 0 };
        let mut localisation = LocalisationLoop::new(&config, Pose::default(), imu, odometry);
        assert!(localisation.cycle(0.05, &shared).is_err());
        localisation.cycle(0.05, &shared).expect("localised");
        let (odometer, x) = {
            let state = shared.state();
            (state.odometer_m, state.pose.x)
        };
        assert!((odometer - 0.008).abs() < 1e-12, "odometer {odometer}");
        assert!((x - 0.008).abs() < 1e-12, "x {x}");
    }

    /// Collects what a closure traces, as text.
    fn traced(f: impl FnOnce()) -> String {
        #[derive(Clone, Default)]
        struct Buffer(Arc<Mutex<Vec<u8>>>);
        impl std::io::Write for Buffer {
            fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
                self.0
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .extend_from_slice(bytes);
                Ok(bytes.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let buffer = Buffer::default();
        let writer = buffer.clone();
        let subscriber = tracing_subscriber::fmt()
            .with_writer(move || writer.clone())
            .with_ansi(false)
            .finish();
        tracing::subscriber::with_default(subscriber, f);
        let bytes = buffer.0.lock().unwrap_or_else(|p| p.into_inner()).clone();
        String::from_utf8_lossy(&bytes).into_owned()
    }

    #[test]
    fn each_wheel_left_out_or_taken_back_is_traced_once() {
        let none = [false; WHEEL_COUNT];
        let mut middle_right = none;
        middle_right[Wheel::MiddleRight.index()] = true;
        let out = traced(|| log_exclusion_changes(none, middle_right));
        assert!(
            out.contains("MiddleRight") && out.contains("leaving the wheel out"),
            "{out}"
        );
        assert_eq!(out.lines().count(), 1, "{out}");
        let back = traced(|| log_exclusion_changes(middle_right, none));
        assert!(
            back.contains("MiddleRight") && back.contains("agrees with the others again"),
            "{back}"
        );
        // No change, no line: a wheel left out for a whole drive is traced once.
        assert_eq!(
            traced(|| log_exclusion_changes(middle_right, middle_right)),
            ""
        );
    }
}

//! The rover's `rover.toml` (`rover_fw::config`).
//!
//! A config that loads must pass its own validation, and everything the rover builds
//! from it at start must take it: every mapped servo a distinct valid address, the
//! output scheduler, the wheel encoders' counter ids and board set-up, and the
//! navigation stack, which then runs half a second on a simulated clock.

use std::collections::HashSet;
use std::time::Duration;

use rover_fw::config::Config;
use rover_fw::drivers::counter::{Am9513, CounterId};
use rover_fw::drivers::mock::MockPorts;
use rover_fw::drivers::sv203::OutputScheduler;
use rover_fw::nav::ackermann::WHEEL_COUNT;
use rover_fw::nav::goal::Plan;
use rover_fw::nav::heading::ImuSample;
use rover_fw::nav::pose::{Point, Pose};
use rover_fw::runtime::clock::ManualClock;
use rover_fw::runtime::hardware::{
    DriveActuator, DriveCommand, HardwareError, ImuSource, WheelOdometry,
};
use rover_fw::runtime::stack::NavStack;

/// Mapped servos: six drive, four steering, camera pan and tilt.
const MAPPED_SERVOS: usize = 12;
/// Simulated time the navigation stack runs per input.
const RUN: Duration = Duration::from_millis(500);

/// Arbitrary bytes as `rover.toml`.
pub fn rover_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = Config::parse(text) else {
        return;
    };
    if let Err(e) = config.validate() {
        panic!("a loaded config fails its own validation: {e}");
    }
    let servos = &config.sv203;
    let all = servos.all_servos();
    assert_eq!(
        all.len(),
        MAPPED_SERVOS,
        "a mapped servo has no valid address"
    );
    assert_eq!(
        all.iter().collect::<HashSet<_>>().len(),
        all.len(),
        "a servo mapped twice"
    );
    assert_eq!(servos.drive_servos().len(), 6);
    assert_eq!(servos.steering_servos().len(), 4);
    if let Err(e) = OutputScheduler::new::<()>(servos.scheduler_config(), &all) {
        panic!("the output scheduler refuses a loaded config: {e:?}");
    }
    let counter = &config.counter;
    assert!(
        counter.wheels.iter().all(|&n| CounterId::new(n).is_some()),
        "a wheel on no counter: {:?}",
        counter.wheels
    );
    // The mock board reads 0xFF everywhere; whatever it makes of that, no panic.
    let _ = counter.encoder_wheels(Am9513::new(MockPorts::default(), counter.board_config()));
    let imu = config.imu.driver_config();
    assert!(
        imu.tick_s.is_finite() && imu.tick_s > 0.0,
        "tick {}",
        imu.tick_s
    );
    run_nav_stack(&config);
}

/// The navigation stack on still hardware, asked to go one metre ahead.
fn run_nav_stack(config: &Config) {
    let nav = &config.nav;
    let clock = ManualClock::new();
    let mut stack = NavStack::new(nav, Pose::default(), StillImu, NoTravel, Idle);
    stack.shared.publish_plan(Plan::through(
        Point::default(),
        &[Point { x: 1.0, y: 0.0 }],
        nav.goal.waypoint_spacing_m,
        nav.goal.cruise_speed_mps,
    ));
    stack
        .loops
        .run_lockstep(&clock, &stack.shared, |_, now| now > RUN);
    let pose = stack.shared.status().pose;
    assert!(
        pose.x.is_finite() && pose.y.is_finite() && pose.heading.is_finite(),
        "pose {pose:?}"
    );
}

struct StillImu;

impl ImuSource for StillImu {
    fn read(&mut self) -> Result<ImuSample, HardwareError> {
        Ok(ImuSample {
            yaw_rate_rps: 0.0,
            stabilised_yaw_rad: Some(0.0),
        })
    }
}

struct NoTravel;

impl WheelOdometry for NoTravel {
    fn read_travel(&mut self) -> Result<[Option<f64>; WHEEL_COUNT], HardwareError> {
        Ok([Some(0.0); WHEEL_COUNT])
    }
}

struct Idle;

impl DriveActuator for Idle {
    fn apply(&mut self, _: &DriveCommand) -> Result<(), HardwareError> {
        Ok(())
    }

    fn stop_all(&mut self) -> Result<(), HardwareError> {
        Ok(())
    }
}

//! Assembles the navigation stack: the three loops over one shared state, with
//! the failsafe on the drive actuator.

use std::sync::{Arc, Mutex};

use super::hardware::{DriveActuator, ImuSource, WheelOdometry};
use super::runner::NavLoops;
use super::shared::{Failsafe, Shared};
use super::tasks::{ControlLoop, GoalLoop, LocalisationLoop};
use crate::config::nav::NavConfig;
use crate::nav::pose::Pose;

/// The loops and the state they share, ready to run.
pub struct NavStack {
    /// The loops (localisation, goal management, control, in that order).
    pub loops: NavLoops,
    /// Their shared state; publish a plan here.
    pub shared: Arc<Shared>,
}

impl NavStack {
    /// Builds the stack at the configured rates, starting at `start`.
    pub fn new<I, O, A>(config: &NavConfig, start: Pose, imu: I, odometry: O, actuator: A) -> Self
    where
        I: ImuSource + 'static,
        O: WheelOdometry + 'static,
        A: DriveActuator + 'static,
    {
        let actuator = Arc::new(Mutex::new(actuator));
        let shared = Shared::new(Failsafe::new(Arc::clone(&actuator)));
        shared.state().pose = start;
        let errors = config.failsafe_after_errors;
        let mut loops = NavLoops::new();
        loops.add(
            Box::new(LocalisationLoop::new(config, start, imu, odometry)),
            config.localisation_hz,
            errors,
        );
        loops.add(Box::new(GoalLoop::new(config)), config.goal_hz, errors);
        loops.add(
            Box::new(ControlLoop::new(config, actuator)),
            config.control_hz,
            errors,
        );
        loops.set_overrun_limit(std::time::Duration::from_secs_f64(config.overrun_limit_s));
        Self { loops, shared }
    }
}

//! What the agent commands: the navigation stack, seen in the mission frame.
//!
//! The stack runs in the rover's start frame (dead reckoning starts at the origin,
//! heading zero); the mission names places in its own frame, where the rover starts
//! at `[agent] start` facing `start_heading_rad`. [`NavBody`] converts both ways.
//!
//! With a navigation loop (the rover has cameras), a Goto is the loop's goal: it
//! maps, plans around what it sees and publishes the plans; without one, the
//! straight line to the goal is the plan.

use std::sync::Arc;
use std::time::Duration;

use super::mission::Observation;
use crate::config::NavConfig;
use crate::nav::goal::{GoalMode, Plan};
use crate::nav::pose::{Point, Pose};
use crate::navigation::{NavLoop, NavPhase};
use crate::runtime::shared::Shared;

/// The rover's body as the agent drives it.
pub trait RoverBody: Send {
    /// Its state now.
    fn observe(&self, now: Duration) -> Observation;
    /// Plans from where it is to `goal` (mission frame) and drives.
    fn drive_to(&mut self, goal: Point);
    /// Stops the wheels now and keeps them stopped.
    fn hold(&mut self);
    /// Called every agent step.
    fn step(&mut self) {}
}

/// Where the start frame sits in the mission frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissionFrame {
    /// The rover's start pose in the mission frame.
    pub origin: Pose,
}

impl MissionFrame {
    /// A start-frame pose in the mission frame.
    pub fn to_mission(&self, pose: Pose) -> Pose {
        let (s, c) = self.origin.heading.sin_cos();
        Pose {
            x: self.origin.x + c * pose.x - s * pose.y,
            y: self.origin.y + s * pose.x + c * pose.y,
            heading: self.origin.heading + pose.heading,
        }
    }

    /// A mission-frame point in the start frame.
    pub fn to_start(&self, point: Point) -> Point {
        let (x, y) = self.origin.to_local(point);
        Point::new(x, y)
    }
}

/// The navigation stack behind its shared state.
pub struct NavBody {
    shared: Arc<Shared>,
    frame: MissionFrame,
    spacing_m: f64,
    cruise_mps: f64,
    /// A plan was published and the wheels are released once goal management has
    /// taken it: before, the control loop would still steer for the old target.
    release_when_taken: bool,
    /// The navigation loop, and the id of the goal it was given last.
    navigation: Option<(NavLoop, u64)>,
}

impl NavBody {
    /// The body of the stack behind `shared`, planning with `nav`'s spacing and
    /// cruise speed. It starts held.
    pub fn new(shared: Arc<Shared>, nav: &NavConfig, frame: MissionFrame) -> Self {
        shared.failsafe().hold();
        Self {
            shared,
            frame,
            spacing_m: nav.goal.waypoint_spacing_m,
            cruise_mps: nav.goal.cruise_speed_mps,
            release_when_taken: false,
            navigation: None,
        }
    }

    /// The same body with Gotos through the navigation loop `nav_loop`.
    pub fn with_navigation(mut self, nav_loop: NavLoop) -> Self {
        self.navigation = Some((nav_loop, 0));
        self
    }

    /// The navigation loop's phase for its current goal, once it took it.
    fn navigation_phase(&self) -> Option<NavPhase> {
        let (nav_loop, id) = self.navigation.as_ref()?;
        let status = nav_loop.status();
        (status.phase_goal_id == *id && *id > 0).then_some(status.phase)
    }
}

impl RoverBody for NavBody {
    fn observe(&self, now: Duration) -> Observation {
        let (pose, speed_mps, odometer_m, plan_done) = {
            let state = self.shared.state();
            // Goal management's Arrived speaks of the plan it holds: not yet of one
            // still waiting to be taken.
            let done = state.mode == GoalMode::Arrived
                && state.new_plan.is_none()
                && !self.release_when_taken;
            (state.pose, state.speed_mps, state.odometer_m, done)
        };
        let phase = self.navigation_phase();
        // With the loop, the plan goal management holds may be a partial one:
        // only the loop says when the goal is reached.
        let plan_done = match (&self.navigation, &phase) {
            (None, _) => plan_done,
            (Some(_), phase) => matches!(phase, Some(NavPhase::Arrived)),
        };
        let drive_failure = match phase {
            Some(NavPhase::Failed(failure)) => Some(failure.to_string()),
            _ => None,
        };
        let failsafe = self.shared.failsafe();
        let fault = failsafe.reason().map(|reason| {
            let stop = failsafe.stop_record();
            if stop.is_sent() {
                reason.to_string()
            } else {
                format!("{reason}; {stop}")
            }
        });
        Observation {
            now,
            pose: self.frame.to_mission(pose),
            speed_mps,
            odometer_m,
            plan_done,
            fault,
            drive_failure,
        }
    }

    fn drive_to(&mut self, goal: Point) {
        let to = self.frame.to_start(goal);
        if let Some((nav_loop, id)) = self.navigation.as_mut() {
            *id = nav_loop.goto(to);
        } else {
            let from = self.shared.state().pose.position();
            self.shared
                .publish_plan(Plan::through(from, &[to], self.spacing_m, self.cruise_mps));
        }
        self.release_when_taken = true;
    }

    fn hold(&mut self) {
        self.release_when_taken = false;
        self.shared.failsafe().hold();
        // Goal management forgets the old plan, so nothing steers for it later.
        match self.navigation.as_mut() {
            Some((nav_loop, _)) => nav_loop.stop(),
            None => self.shared.publish_plan(Plan::default()),
        }
    }

    fn step(&mut self) {
        // With the loop, its first plan for the goal must be out and taken.
        let loop_ready = self.navigation.is_none() || self.navigation_phase().is_some();
        if self.release_when_taken && loop_ready && self.shared.state().new_plan.is_none() {
            self.release_when_taken = false;
            self.shared.failsafe().release();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mission_frame_and_the_start_frame_convert_both_ways() {
        let frame = MissionFrame {
            origin: Pose {
                x: 3.0,
                y: -1.0,
                heading: std::f64::consts::FRAC_PI_2,
            },
        };
        // One metre ahead of a rover facing +y is one metre up in y.
        let ahead = frame.to_mission(Pose {
            x: 1.0,
            y: 0.0,
            heading: 0.0,
        });
        assert!(
            (ahead.x - 3.0).abs() < 1e-12 && (ahead.y - 0.0).abs() < 1e-12,
            "{ahead:?}"
        );
        let back = frame.to_start(Point::new(ahead.x, ahead.y));
        assert!(
            (back.x - 1.0).abs() < 1e-12 && back.y.abs() < 1e-12,
            "{back:?}"
        );
    }
}

//! Goal management (thesis section 6.6.2, fig. 6.24): which waypoint the control
//! loop drives to next, and when the path is done.

use super::pose::{Point, Pose};
use super::position_control::PositionController;

/// One point of a plan with its speed schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Where, in the start frame.
    pub point: Point,
    /// Speed to drive towards it, m/s (thesis: 0.08 in free space, 0 in unknown
    /// space, which holds the rover until navigation clears it).
    pub speed_mps: f64,
    /// A waypoint the rover must reach (a goal the operator gave); the filled-in
    /// points between goals may be skipped.
    pub required: bool,
}

/// A path: waypoints in driving order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plan {
    /// The waypoints, in order.
    pub waypoints: Vec<Waypoint>,
}

impl Plan {
    /// Fills the polyline `start -> goals...` in with points at most `spacing_m`
    /// apart (the thesis's planner emits points about 15 cm apart); the goals
    /// themselves are marked required.
    pub fn through(start: Point, goals: &[Point], spacing_m: f64, speed_mps: f64) -> Plan {
        let mut waypoints = Vec::new();
        let mut from = start;
        for &goal in goals {
            let steps = (from.distance_to(goal) / spacing_m).ceil().max(1.0) as usize;
            for k in 1..steps {
                let f = k as f64 / steps as f64;
                let point = Point::new(
                    from.x + f * (goal.x - from.x),
                    from.y + f * (goal.y - from.y),
                );
                waypoints.push(Waypoint {
                    point,
                    speed_mps,
                    required: false,
                });
            }
            waypoints.push(Waypoint {
                point: goal,
                speed_mps,
                required: true,
            });
            from = goal;
        }
        Plan { waypoints }
    }
}

/// What goal management is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalMode {
    /// No plan.
    Idle,
    /// Driving towards a waypoint.
    Driving,
    /// Every waypoint of the plan is done.
    Arrived,
}

/// Output of one goal-management step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalOutput {
    /// The waypoint to drive to (`None` when idle or arrived).
    pub target: Option<Waypoint>,
    /// Desired speed, m/s.
    pub desired_speed_mps: f64,
    /// Current mode.
    pub mode: GoalMode,
}

/// Settings of the goal manager.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalRules {
    /// A waypoint is reached within this distance, metres.
    pub reach_radius_m: f64,
    /// Skip a waypoint when the next one is closer (thesis section 6.6.2).
    pub skip_when_next_closer: bool,
    /// Skip a waypoint no forward arc can reach.
    pub skip_unreachable: bool,
    /// Control aims at the first filled-in waypoint at least this far away
    /// (0: the current waypoint, as in the thesis).
    pub lookahead_m: f64,
}

/// Goal manager: `step(pose) -> next waypoint`.
#[derive(Debug, Clone)]
pub struct GoalManager {
    rules: GoalRules,
    reachability: PositionController,
    plan: Plan,
    index: usize,
    reached_required: usize,
    skipped: usize,
}

impl GoalManager {
    /// An idle goal manager.
    pub fn new(rules: GoalRules, reachability: PositionController) -> Self {
        Self {
            rules,
            reachability,
            plan: Plan::default(),
            index: 0,
            reached_required: 0,
            skipped: 0,
        }
    }

    /// Takes a new plan (thesis: the third test, a plan recomputed by navigation).
    pub fn set_plan(&mut self, plan: Plan) {
        self.plan = plan;
        self.index = 0;
        self.reached_required = 0;
    }

    /// Required waypoints reached so far in the current plan.
    pub fn reached_required(&self) -> usize {
        self.reached_required
    }

    /// Filled-in waypoints skipped so far.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// Index of the current waypoint in the plan.
    pub fn index(&self) -> usize {
        self.index
    }

    /// One goal-management step at `pose`.
    pub fn step(&mut self, pose: Pose) -> GoalOutput {
        while let Some(&current) = self.plan.waypoints.get(self.index) {
            let here = pose.position();
            if here.distance_to(current.point) <= self.rules.reach_radius_m {
                // First test: reached, take the next one.
                self.reached_required += usize::from(current.required);
                self.index += 1;
            } else if !current.required && self.should_skip(pose, current) {
                self.skipped += 1;
                self.index += 1;
            } else {
                break;
            }
        }
        match self.plan.waypoints.get(self.index) {
            Some(&current) => GoalOutput {
                target: Some(self.lookahead_target(pose, current)),
                desired_speed_mps: current.speed_mps,
                mode: GoalMode::Driving,
            },
            None => {
                let mode = if self.plan.waypoints.is_empty() {
                    GoalMode::Idle
                } else {
                    GoalMode::Arrived
                };
                GoalOutput {
                    target: None,
                    desired_speed_mps: 0.0,
                    mode,
                }
            }
        }
    }

    /// The point control steers for. Chasing a waypoint 15 cm ahead with a circle
    /// fit commands ever tighter turns as it nears it, and with the servo line's
    /// latency the rover weaves; aiming further along the path (pure pursuit)
    /// smooths that. The aim never passes the next required waypoint, and skips
    /// filled-in points inside the minimum turning circles.
    fn lookahead_target(&self, pose: Pose, current: Waypoint) -> Waypoint {
        let here = pose.position();
        for &waypoint in &self.plan.waypoints[self.index..] {
            let far_enough = here.distance_to(waypoint.point) >= self.rules.lookahead_m;
            if waypoint.required
                || (far_enough && self.reachability.step(pose, waypoint.point).reachable)
            {
                return waypoint;
            }
        }
        self.plan.waypoints.last().copied().unwrap_or(current)
    }

    /// Second test (thesis section 6.6.2): move on when the next waypoint is closer
    /// than the current one or than the segment between them, or when the current
    /// one is unreachable with the minimum turning radius.
    fn should_skip(&self, pose: Pose, current: Waypoint) -> bool {
        let here = pose.position();
        if self.rules.skip_when_next_closer
            && let Some(next) = self.plan.waypoints.get(self.index + 1)
        {
            let to_next = here.distance_to(next.point);
            if to_next < here.distance_to(current.point)
                || to_next < current.point.distance_to(next.point)
            {
                return true;
            }
        }
        self.rules.skip_unreachable && !self.reachability.step(pose, current.point).reachable
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nav::{GeometryConfig, PositionConfig};

    fn manager() -> GoalManager {
        let rules = GoalRules {
            reach_radius_m: 0.1,
            skip_when_next_closer: true,
            skip_unreachable: true,
            lookahead_m: 0.0,
        };
        GoalManager::new(
            rules,
            PositionController::new(&PositionConfig::default(), &GeometryConfig::default()),
        )
    }

    fn at(x: f64, y: f64, heading: f64) -> Pose {
        Pose { x, y, heading }
    }

    #[test]
    fn a_sparse_path_is_filled_in_at_the_spacing_with_goals_required() {
        let plan = Plan::through(
            Point::default(),
            &[Point::new(1.0, 0.0), Point::new(1.0, 0.3)],
            0.15,
            0.08,
        );
        assert_eq!(plan.waypoints.len(), 7 + 2);
        assert!((plan.waypoints[0].point.x - 1.0 / 7.0).abs() < 1e-12);
        let required: Vec<bool> = plan.waypoints.iter().map(|w| w.required).collect();
        assert_eq!(required.iter().filter(|&&r| r).count(), 2);
        assert!(required[6] && required[8]);
    }

    #[test]
    fn without_a_plan_the_rover_idles() {
        assert_eq!(manager().step(Pose::default()).mode, GoalMode::Idle);
    }

    #[test]
    fn reaching_a_waypoint_moves_on_to_the_next() {
        let mut goals = manager();
        goals.set_plan(Plan::through(
            Point::default(),
            &[Point::new(1.0, 0.0), Point::new(2.0, 0.0)],
            1.0,
            0.08,
        ));
        assert_eq!(
            goals.step(at(0.5, 0.0, 0.0)).target.map(|w| w.point),
            Some(Point::new(1.0, 0.0))
        );
        let output = goals.step(at(0.95, 0.02, 0.0));
        assert_eq!(output.target.map(|w| w.point), Some(Point::new(2.0, 0.0)));
        assert_eq!(goals.reached_required(), 1);
    }

    #[test]
    fn a_filled_in_waypoint_is_skipped_when_the_next_is_closer() {
        let mut goals = manager();
        goals.set_plan(Plan::through(
            Point::default(),
            &[Point::new(0.6, 0.0)],
            0.3,
            0.08,
        ));
        // The rover went wide of (0.3, 0) and is now nearer (0.6, 0).
        let output = goals.step(at(0.5, 0.2, 0.0));
        assert_eq!(output.target.map(|w| w.point), Some(Point::new(0.6, 0.0)));
        assert_eq!(goals.skipped(), 1);
    }

    #[test]
    fn a_filled_in_waypoint_inside_the_turning_circle_is_skipped_but_a_goal_is_not() {
        let mut goals = manager();
        let plan = Plan {
            waypoints: vec![
                Waypoint {
                    point: Point::new(0.1, 0.3),
                    speed_mps: 0.08,
                    required: false,
                },
                Waypoint {
                    point: Point::new(0.15, 0.35),
                    speed_mps: 0.08,
                    required: true,
                },
                Waypoint {
                    point: Point::new(3.0, 3.0),
                    speed_mps: 0.08,
                    required: true,
                },
            ],
        };
        goals.set_plan(plan);
        let output = goals.step(Pose::default());
        assert_eq!(output.target.map(|w| w.point), Some(Point::new(0.15, 0.35)));
    }

    #[test]
    fn the_last_waypoint_reached_means_arrived_and_zero_speed() {
        let mut goals = manager();
        goals.set_plan(Plan::through(
            Point::default(),
            &[Point::new(0.5, 0.0)],
            1.0,
            0.08,
        ));
        let output = goals.step(at(0.45, 0.0, 0.0));
        assert_eq!(output.mode, GoalMode::Arrived);
        assert_eq!(output.desired_speed_mps, 0.0);
    }

    #[test]
    fn a_new_plan_replaces_the_old_one() {
        let mut goals = manager();
        goals.set_plan(Plan::through(
            Point::default(),
            &[Point::new(5.0, 0.0)],
            1.0,
            0.08,
        ));
        goals.step(Pose::default());
        goals.set_plan(Plan::through(
            Point::default(),
            &[Point::new(0.0, -2.0)],
            5.0,
            0.05,
        ));
        let output = goals.step(Pose::default());
        assert_eq!(output.target.map(|w| w.point), Some(Point::new(0.0, -2.0)));
        assert_eq!(output.desired_speed_mps, 0.05);
    }

    #[test]
    fn with_a_lookahead_control_aims_further_along_but_never_past_a_goal() {
        let rules = GoalRules {
            reach_radius_m: 0.1,
            skip_when_next_closer: true,
            skip_unreachable: true,
            lookahead_m: 0.5,
        };
        let reach = PositionController::new(&PositionConfig::default(), &GeometryConfig::default());
        let mut goals = GoalManager::new(rules, reach);
        let goal_list = [Point::new(1.0, 0.0), Point::new(1.0, 1.0)];
        goals.set_plan(Plan::through(Point::default(), &goal_list, 0.1, 0.08));
        let aim = goals.step(Pose::default()).target.map(|w| w.point.x);
        assert!(aim.is_some_and(|x| (x - 0.5).abs() < 1e-9), "{aim:?}");
        let aim = goals.step(at(0.7, 0.0, 0.0)).target.map(|w| w.point);
        assert_eq!(aim, Some(Point::new(1.0, 0.0)));
    }
}

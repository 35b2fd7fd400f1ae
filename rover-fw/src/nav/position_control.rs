//! Position control (thesis section 6.5.1, fig. 6.19): the circle through the rover
//! and the next waypoint, tangent to the current heading, its radius found by
//! bisection.

use super::ackermann::Curvature;
use super::pose::{Point, Pose};
use crate::config::nav::{GeometryConfig, PositionConfig};

/// What the position controller decided for one waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnSolution {
    /// The path curvature to command (left positive).
    pub curvature: Curvature,
    /// False when the waypoint lies inside a minimum-radius turning circle: no
    /// forward arc from this pose passes through it.
    pub reachable: bool,
}

/// Circle-fitting position controller.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionController {
    min_radius_m: f64,
    max_radius_m: f64,
    iterations: u32,
    straight_beyond_max: bool,
    tightest_when_behind: bool,
    approach_margin: f64,
}

impl PositionController {
    /// A controller searching `geometry.min_turn_radius_m ..= position.max_search_radius_m`.
    pub fn new(position: &PositionConfig, geometry: &GeometryConfig) -> Self {
        Self {
            min_radius_m: geometry.min_turn_radius_m,
            max_radius_m: position.max_search_radius_m,
            iterations: position.bisection_iterations,
            straight_beyond_max: position.straight_beyond_max_radius,
            tightest_when_behind: position.tightest_when_behind,
            approach_margin: position.approach_margin,
        }
    }

    /// The turn that takes the rover at `pose` through `waypoint`.
    ///
    /// In the rover frame the waypoint is at (ahead, left); a circle tangent to the
    /// heading has its centre at (0, +-R), and passes through the waypoint when
    /// `g(R) = |centre - waypoint| - R` is zero. `g` decreases with R, so the
    /// thesis's bisection between the minimum and maximum radius converges on it
    /// (ten halvings of 3.55 m: 3.5 mm resolution).
    pub fn step(&self, pose: Pose, waypoint: Point) -> TurnSolution {
        let (ahead, left) = pose.to_local(waypoint);
        let side = if left >= 0.0 { 1.0 } else { -1.0 };
        let lateral = left.abs();
        let g = |radius: f64| ahead.hypot(lateral - radius) - radius;
        let tightest = Curvature(side / self.min_radius_m);
        // Inside the circle of the minimum radius no forward arc passes through the
        // waypoint; within the approach margin one does, but with no authority left
        // to correct the servo latency and turn slip, so the rover would orbit it.
        if g(self.approach_margin * self.min_radius_m) < -1e-9 {
            return TurnSolution {
                curvature: tightest,
                reachable: false,
            };
        }
        if ahead < 0.0 && self.tightest_when_behind {
            // Behind: the tangent circle through the point is a long loop (up to
            // 4 m wide); turning hardest brings the point ahead soonest.
            return TurnSolution {
                curvature: tightest,
                reachable: true,
            };
        }
        if g(self.max_radius_m) > 0.0 {
            // Wider than the search range: nearly straight ahead, or behind and
            // nearly on the heading line (then turning hardest is quickest).
            let curvature = match (ahead > 0.0, self.straight_beyond_max) {
                (true, true) => Curvature::STRAIGHT,
                (true, false) => Curvature(side / self.max_radius_m),
                (false, _) => tightest,
            };
            return TurnSolution {
                curvature,
                reachable: true,
            };
        }
        let (mut low, mut high) = (self.min_radius_m, self.max_radius_m);
        for _ in 0..self.iterations {
            let middle = (low + high) / 2.0;
            if g(middle) > 0.0 {
                low = middle;
            } else {
                high = middle;
            }
        }
        TurnSolution {
            curvature: Curvature(side / ((low + high) / 2.0)),
            reachable: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn controller() -> PositionController {
        PositionController::new(&PositionConfig::default(), &GeometryConfig::default())
    }

    /// The tangent circle through (ahead, left) has radius (ahead^2 + left^2) / (2 |left|).
    fn analytic_radius(ahead: f64, left: f64) -> f64 {
        (ahead * ahead + left * left) / (2.0 * left.abs())
    }

    #[test]
    fn bisection_finds_the_analytic_radius_within_its_resolution() {
        let resolution = (4.0 - 0.45) / 2f64.powi(11);
        for (ahead, left) in [(1.0, 0.5), (0.6, 0.4), (1.5, -0.4), (0.6, 0.8), (0.1, -1.2)] {
            let solution = controller().step(Pose::default(), Point::new(ahead, left));
            assert!(solution.reachable);
            let radius = solution.curvature.radius_m();
            let expected = analytic_radius(ahead, left) * left.signum();
            assert!(
                (radius - expected).abs() <= resolution + 1e-12,
                "{ahead},{left}: {radius} vs {expected}"
            );
        }
    }

    #[test]
    fn the_search_works_in_the_rover_frame_not_the_world_frame() {
        let pose = Pose {
            x: 2.0,
            y: 1.0,
            heading: std::f64::consts::PI,
        };
        // One metre ahead and half a metre to the rover's right.
        let solution = controller().step(pose, Point::new(1.0, 1.5));
        let expected = -analytic_radius(1.0, 0.5);
        assert!((solution.curvature.radius_m() - expected).abs() < 0.002);
    }

    #[test]
    fn a_waypoint_nearly_straight_ahead_is_driven_straight() {
        let solution = controller().step(Pose::default(), Point::new(2.0, 0.1));
        assert_eq!(
            solution,
            TurnSolution {
                curvature: Curvature::STRAIGHT,
                reachable: true
            }
        );
    }

    #[test]
    fn the_thesis_saturates_at_four_metres_when_straight_driving_is_off() {
        let config = PositionConfig {
            straight_beyond_max_radius: false,
            ..PositionConfig::default()
        };
        let controller = PositionController::new(&config, &GeometryConfig::default());
        let solution = controller.step(Pose::default(), Point::new(2.0, -0.1));
        assert!((solution.curvature.radius_m() + 4.0).abs() < 1e-12);
    }

    #[test]
    fn a_waypoint_inside_the_minimum_turning_circle_is_unreachable() {
        let solution = controller().step(Pose::default(), Point::new(0.2, 0.3));
        assert!(!solution.reachable);
        assert!((solution.curvature.radius_m() - 0.45).abs() < 1e-12);
    }

    #[test]
    fn the_thesis_fits_the_long_circle_through_a_waypoint_behind() {
        let config = PositionConfig {
            tightest_when_behind: false,
            ..PositionConfig::default()
        };
        let controller = PositionController::new(&config, &GeometryConfig::default());
        let solution = controller.step(Pose::default(), Point::new(-0.5, 1.0));
        let expected = analytic_radius(-0.5, 1.0);
        assert!((solution.curvature.radius_m() - expected).abs() < 0.002);
    }

    #[test]
    fn a_waypoint_behind_turns_at_the_minimum_radius_towards_its_side() {
        let solution = controller().step(Pose::default(), Point::new(-0.5, -1.2));
        assert!(solution.reachable);
        assert!((solution.curvature.radius_m() + 0.45).abs() < 1e-12);
    }

    #[test]
    fn a_waypoint_just_outside_the_minimum_circle_is_unreachable_within_the_margin() {
        // Tangent circle radius (0.09 + 0.64) / 1.6 = 0.456 m: on the edge.
        let waypoint = Point::new(0.3, 0.8);
        assert!(!controller().step(Pose::default(), waypoint).reachable);
        let config = PositionConfig {
            approach_margin: 1.0,
            ..PositionConfig::default()
        };
        let controller = PositionController::new(&config, &GeometryConfig::default());
        assert!(controller.step(Pose::default(), waypoint).reachable);
    }

    #[test]
    fn a_waypoint_straight_behind_turns_at_the_minimum_radius() {
        let solution = controller().step(Pose::default(), Point::new(-2.0, 0.0));
        assert!(solution.reachable);
        assert!((solution.curvature.radius_m() - 0.45).abs() < 1e-12);
    }
}

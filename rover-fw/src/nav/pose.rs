//! The rover's pose (x, y, heading) of thesis eq. 6.25 and table 6.1, and the
//! points it drives to, in the start frame: origin where the rover started, x
//! along its initial heading, heading CCW positive.

use serde::Serialize;

/// A point in the start frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Point {
    /// Metres along the rover's initial heading.
    pub x: f64,
    /// Metres to the rover's initial left.
    pub y: f64,
}

impl Point {
    /// The point (x, y).
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to `other`, metres.
    pub fn distance_to(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Position and heading in the start frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Pose {
    /// Metres along the rover's initial heading.
    pub x: f64,
    /// Metres to the rover's initial left.
    pub y: f64,
    /// Radians, CCW positive, zero at start (continuous; wrap it for display).
    pub heading: f64,
}

impl Pose {
    /// The pose's position.
    pub fn position(self) -> Point {
        Point::new(self.x, self.y)
    }

    /// `point` in the rover's own frame: (metres ahead, metres to the left).
    pub fn to_local(self, point: Point) -> (f64, f64) {
        let (dx, dy) = (point.x - self.x, point.y - self.y);
        let (sin, cos) = self.heading.sin_cos();
        (cos * dx + sin * dy, -sin * dx + cos * dy)
    }

    /// This pose seen from `origin`: in the frame whose origin is `origin`'s
    /// position and whose x axis is its heading (a world-frame pose from the
    /// simulator, taken relative to where the rover started).
    pub fn relative_to(self, origin: Pose) -> Pose {
        let (x, y) = origin.to_local(self.position());
        Pose {
            x,
            y,
            heading: self.heading - origin.heading,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_ahead_of_a_rover_facing_north_is_ahead_in_its_frame() {
        let pose = Pose {
            x: 1.0,
            y: 1.0,
            heading: std::f64::consts::FRAC_PI_2,
        };
        let (ahead, left) = pose.to_local(Point::new(0.0, 3.0));
        assert!((ahead - 2.0).abs() < 1e-12);
        assert!((left - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_world_pose_relative_to_the_start_is_in_the_start_frame() {
        let start = Pose {
            x: 5.0,
            y: -2.0,
            heading: std::f64::consts::FRAC_PI_2,
        };
        // One metre north of a start facing north, turned a quarter to the left.
        let now = Pose {
            x: 5.0,
            y: -1.0,
            heading: std::f64::consts::PI,
        };
        let seen = now.relative_to(start);
        assert!(
            (seen.x - 1.0).abs() < 1e-12 && seen.y.abs() < 1e-12,
            "{seen:?}"
        );
        assert!((seen.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(start.relative_to(start), Pose::default());
    }
}

//! Ground truth: what is really happening, for tests to compare with what the rover
//! believes.

use serde::Serialize;

use crate::world::config::{ObjectKind, ObstacleObject};

/// One wheel's true state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct WheelTruth {
    /// Rim distance the wheel has rolled (rotation, not ground travel), metres.
    pub distance_m: f64,
    /// Encoder pulses delivered to the counter board in total (0 for a dead encoder).
    pub encoder_count: u64,
    /// Rim speed now, m/s, signed (forward positive).
    pub rim_speed_mps: f64,
    /// Steering angle now, radians, positive to the left.
    pub steer_rad: f64,
}

/// An object on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObjectTruth {
    /// "cup" or "ball".
    pub kind: &'static str,
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// Radius, metres.
    pub radius_m: f64,
    /// RGB colour.
    pub color: [u8; 3],
    /// Collisions of the rover with this object since start.
    pub collisions: u64,
}

impl From<&ObstacleObject> for ObjectTruth {
    /// The object as placed, with no collisions counted.
    fn from(o: &ObstacleObject) -> Self {
        let kind = match o.kind {
            ObjectKind::Cup => "cup",
            ObjectKind::Ball => "ball",
        };
        Self {
            kind,
            x: o.x,
            y: o.y,
            radius_m: o.radius_m,
            color: o.color,
            collisions: 0,
        }
    }
}

/// The true state of the world at one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundTruth {
    /// Simulated time since start, seconds.
    pub t_s: f64,
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// Heading in [-pi, pi), radians, counter-clockwise from +x.
    pub heading: f64,
    /// Heading without wrapping, radians (for integrating turns).
    pub heading_unwrapped: f64,
    /// Forward speed over the ground, m/s.
    pub speed_mps: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub yaw_rate: f64,
    /// Wheels FL ML RL FR MR RR.
    pub wheels: [WheelTruth; 6],
    /// Actual pan servo position (board 1 servo 7).
    pub pan_position: f64,
    /// Actual tilt servo position (board 1 servo 8).
    pub tilt_position: f64,
    /// Objects on the ground.
    pub objects: Vec<ObjectTruth>,
    /// Indices into `objects` of those the rover's footprint touches now (within
    /// 1 mm; a touch ends when the gap opens beyond 5 mm).
    pub touching: Vec<usize>,
    /// Collisions with objects since start: a touch that begins is one collision,
    /// however long it lasts.
    pub collisions: u64,
    /// Whether an object stopped the rover during the last physics step (the rover
    /// is pushing against it; its wheels slip).
    pub blocked: bool,
}

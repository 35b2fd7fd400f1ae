//! Ackermann steering (thesis section 6.5.1: the radius of turn "translated into
//! steering commands"): for the six-wheel rocker-bogie the front and rear wheels
//! steer, the turning centre lies on the middle axle's line, and each wheel's
//! travel ratio follows its distance from that centre (spec/devices.md, geometry).

use crate::config::nav::GeometryConfig;

pub use crate::drivers::counter::{WHEELS as WHEEL_COUNT, Wheel};

// The wheel type is the drivers' one; the geometry that places it is navigation's.
impl Wheel {
    /// Wheel position in the rover frame (x forward from the middle axle, y left),
    /// metres.
    pub fn position_m(self, geometry: &GeometryConfig) -> (f64, f64) {
        let (l, half) = (geometry.axle_spacing_m, geometry.track_m / 2.0);
        match self {
            Wheel::FrontLeft => (l, half),
            Wheel::MiddleLeft => (0.0, half),
            Wheel::RearLeft => (-l, half),
            Wheel::FrontRight => (l, -half),
            Wheel::MiddleRight => (0.0, -half),
            Wheel::RearRight => (-l, -half),
        }
    }
}

/// The four steered wheels, in the servo map's order (SV203 board 2, servos 1-4).
pub const STEERED_WHEELS: [Wheel; 4] = [
    Wheel::FrontLeft,
    Wheel::RearLeft,
    Wheel::FrontRight,
    Wheel::RearRight,
];

/// A path curvature, 1/m, CCW (left) positive; zero is straight ahead. Curvature
/// rather than radius keeps "straight" finite.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Curvature(pub f64);

impl Curvature {
    /// Straight ahead.
    pub const STRAIGHT: Curvature = Curvature(0.0);

    /// The curvature of a signed turn radius (left positive), metres.
    pub fn from_radius_m(radius_m: f64) -> Self {
        Curvature(1.0 / radius_m)
    }

    /// Signed radius, metres (infinite when straight).
    pub fn radius_m(self) -> f64 {
        1.0 / self.0
    }
}

/// Ackermann kinematics for one rover geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Ackermann {
    geometry: GeometryConfig,
}

impl Ackermann {
    /// Kinematics for `geometry`.
    pub fn new(geometry: &GeometryConfig) -> Self {
        Self {
            geometry: geometry.clone(),
        }
    }

    /// The geometry in use.
    pub fn geometry(&self) -> &GeometryConfig {
        &self.geometry
    }

    /// `curvature` limited to the minimum turning radius.
    pub fn clamp(&self, curvature: Curvature) -> Curvature {
        let max = 1.0 / self.geometry.min_turn_radius_m;
        Curvature(curvature.0.clamp(-max, max))
    }

    /// Steering angle of `wheel`, rad, CCW positive: each wheel's axle points at the
    /// turning centre (0, R), so `tan(delta) = x / (R - y)`, written with
    /// curvature to stay finite when straight. Middle wheels never steer.
    pub fn steering_angle_rad(&self, wheel: Wheel, curvature: Curvature) -> f64 {
        let (x, y) = wheel.position_m(&self.geometry);
        let k = self.clamp(curvature).0;
        (k * x).atan2(1.0 - k * y)
    }

    /// Steering angles of the four steered wheels in servo order (FL, RL, FR, RR).
    pub fn steering_angles_rad(&self, curvature: Curvature) -> [f64; 4] {
        STEERED_WHEELS.map(|wheel| self.steering_angle_rad(wheel, curvature))
    }

    /// How far `wheel` travels per metre travelled by the middle-axle centre: its
    /// distance to the turning centre over the centre's, `sqrt((R-y)^2 + x^2) / |R|`.
    pub fn travel_ratio(&self, wheel: Wheel, curvature: Curvature) -> f64 {
        let (x, y) = wheel.position_m(&self.geometry);
        let k = self.clamp(curvature).0;
        ((1.0 - k * y).powi(2) + (k * x).powi(2)).sqrt()
    }

    /// Travel ratios of all six wheels in servo order.
    pub fn travel_ratios(&self, curvature: Curvature) -> [f64; WHEEL_COUNT] {
        Wheel::ALL.map(|wheel| self.travel_ratio(wheel, curvature))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ackermann() -> Ackermann {
        Ackermann::new(&GeometryConfig::default())
    }

    #[test]
    fn going_straight_leaves_every_wheel_straight_at_equal_speed() {
        let a = ackermann();
        assert_eq!(a.steering_angles_rad(Curvature::STRAIGHT), [0.0; 4]);
        assert_eq!(a.travel_ratios(Curvature::STRAIGHT), [1.0; 6]);
    }

    #[test]
    fn a_left_turn_at_the_minimum_radius_gives_the_hand_computed_angles() {
        // R = 0.45 m: inner (left) front atan(0.18 / 0.30) = 30.964 deg,
        // outer (right) front atan(0.18 / 0.60) = 16.699 deg; rear wheels mirror.
        let [fl, rl, fr, rr] = ackermann().steering_angles_rad(Curvature::from_radius_m(0.45));
        assert!((fl.to_degrees() - 30.963_756).abs() < 1e-5);
        assert!((fr.to_degrees() - 16.699_244).abs() < 1e-5);
        assert!((rl + fl).abs() < 1e-12);
        assert!((rr + fr).abs() < 1e-12);
    }

    #[test]
    fn a_right_turn_mirrors_a_left_turn() {
        let a = ackermann();
        let [fl, rl, fr, rr] = a.steering_angles_rad(Curvature::from_radius_m(1.0));
        let [fl_r, rl_r, fr_r, rr_r] = a.steering_angles_rad(Curvature::from_radius_m(-1.0));
        assert!((fl + fr_r).abs() < 1e-12 && (fr + fl_r).abs() < 1e-12);
        assert!((rl + rr_r).abs() < 1e-12 && (rr + rl_r).abs() < 1e-12);
    }

    #[test]
    fn turns_tighter_than_the_minimum_radius_are_clamped() {
        let a = ackermann();
        let tight = a.steering_angles_rad(Curvature::from_radius_m(0.2));
        let minimum = a.steering_angles_rad(Curvature::from_radius_m(0.45));
        assert_eq!(tight, minimum);
    }

    #[test]
    fn wheel_travel_ratios_follow_their_distance_to_the_turning_centre() {
        // R = 1 m left: middle-left at 0.85 m, middle-right at 1.15 m,
        // front-left at sqrt(0.85^2 + 0.18^2).
        let ratios = ackermann().travel_ratios(Curvature::from_radius_m(1.0));
        assert!((ratios[1] - 0.85).abs() < 1e-12);
        assert!((ratios[4] - 1.15).abs() < 1e-12);
        assert!((ratios[0] - (0.85f64.powi(2) + 0.0324).sqrt()).abs() < 1e-12);
        assert!((ratios[0] - ratios[2]).abs() < 1e-12);
    }
}

//! The curve the rover drives through the waypoints (thesis 6.3.3-6.3.4, eqs.
//! 6.9, 6.14-6.19, Figure 6.14).
//!
//! Each segment is a cubic solved on its own from eq. 6.16: it starts and ends at
//! its two waypoints with tangents `(cos angle, sin angle) x coeff_dilatation`. The
//! dilatation is proportional to the segment's length (thesis: "proportional to the
//! distance between the 2 points generates reasonable curves"). The tangent at a
//! waypoint is a weighted average of the two segments' directions (thesis 6.3.3);
//! each direction is weighted by the inverse of its segment's length, so the
//! shorter segment stays nearly straight and the turn is spread over the longer one,
//! which the thesis notes is the one less crowded with obstacles. Speed,
//! acceleration and turning radius follow from the derivatives (eqs. 6.17-6.19).

use crate::nav::Point;

/// One segment `S(t) = a t^3 + b t^2 + c t + d`, t in 0..1 (eq. 6.9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HermiteSegment {
    a: [f64; 2],
    b: [f64; 2],
    c: [f64; 2],
    d: [f64; 2],
    chord_m: f64,
}

impl HermiteSegment {
    /// The segment of eq. 6.16 from `p0` leaving at `angle0` to `p1` arriving at
    /// `angle1` (radians), both tangents of length `dilatation x |p1 - p0|`.
    pub fn new(p0: Point, angle0: f64, p1: Point, angle1: f64, dilatation: f64) -> Self {
        let (s0, c0) = angle0.sin_cos();
        let (s1, c1) = angle1.sin_cos();
        Self::from_unit_tangents(p0, (c0, s0), p1, (c1, s1), dilatation)
    }

    /// As [`HermiteSegment::new`], with the tangent directions as unit vectors.
    pub fn from_unit_tangents(
        p0: Point,
        u0: (f64, f64),
        p1: Point,
        u1: (f64, f64),
        dilatation: f64,
    ) -> Self {
        let chord_m = ((p1.x - p0.x).powi(2) + (p1.y - p0.y).powi(2)).sqrt();
        let k = dilatation * chord_m;
        let m0 = [u0.0 * k, u0.1 * k];
        let m1 = [u1.0 * k, u1.1 * k];
        let (p0, p1) = ([p0.x, p0.y], [p1.x, p1.y]);
        let mut s = Self {
            a: [0.0; 2],
            b: [0.0; 2],
            c: [0.0; 2],
            d: [0.0; 2],
            chord_m,
        };
        for i in 0..2 {
            // S(0) = p0, S'(0) = m0, S(1) = p1, S'(1) = m1.
            s.d[i] = p0[i];
            s.c[i] = m0[i];
            s.b[i] = 3.0 * (p1[i] - p0[i]) - 2.0 * m0[i] - m1[i];
            s.a[i] = 2.0 * (p0[i] - p1[i]) + m0[i] + m1[i];
        }
        s
    }

    /// Straight-line distance between the segment's ends, metres.
    pub fn chord_m(&self) -> f64 {
        self.chord_m
    }

    /// An upper bound of `|dS/dt|` over 0..1, metres per unit of t.
    pub fn speed_bound(&self) -> f64 {
        let n = |v: [f64; 2]| v[0].hypot(v[1]);
        3.0 * n(self.a) + 2.0 * n(self.b) + n(self.c)
    }

    /// The point at `t`.
    pub fn point(&self, t: f64) -> Point {
        let f = |i: usize| ((self.a[i] * t + self.b[i]) * t + self.c[i]) * t + self.d[i];
        Point::new(f(0), f(1))
    }

    /// `dS/dt` at `t` (eq. 6.17).
    pub fn velocity(&self, t: f64) -> (f64, f64) {
        let f = |i: usize| (3.0 * self.a[i] * t + 2.0 * self.b[i]) * t + self.c[i];
        (f(0), f(1))
    }

    /// `d2S/dt2` at `t` (eq. 6.18).
    pub fn acceleration(&self, t: f64) -> (f64, f64) {
        let f = |i: usize| 6.0 * self.a[i] * t + 2.0 * self.b[i];
        (f(0), f(1))
    }

    /// Turning radius at `t`, metres (eq. 6.19: `R = V^2 / A_normal`, with `A_normal`
    /// the acceleration across the velocity); infinite on a straight stretch, 0 at a
    /// cusp where the curve stops.
    pub fn turn_radius(&self, t: f64) -> f64 {
        let (vx, vy) = self.velocity(t);
        let (ax, ay) = self.acceleration(t);
        let v = vx.hypot(vy);
        if v < 1e-12 {
            return 0.0;
        }
        let a_normal = (vx * ay - vy * ax).abs() / v;
        if a_normal < 1e-15 {
            f64::INFINITY
        } else {
            v * v / a_normal
        }
    }

    /// Whether the turning radius stays at or above `min_radius_m` at `samples + 1`
    /// evenly spaced values of t.
    pub fn radius_at_least(&self, min_radius_m: f64, samples: usize) -> bool {
        let n = samples.max(1);
        // The ends first: that is where a blended tangent usually bends hardest.
        let order = [0, n].into_iter().chain(1..n);
        order.into_iter().all(|i| {
            let t = i as f64 / n as f64;
            let (vx, vy) = self.velocity(t);
            let (ax, ay) = self.acceleration(t);
            let v2 = vx * vx + vy * vy;
            // R >= r  <=>  |V|^3 >= r |V x A|, without a division or a root.
            v2 > 1e-18 && v2 * v2 * v2 >= (min_radius_m * (vx * ay - vy * ax)).powi(2)
        })
    }
}

/// Tangent angle at a waypoint between an incoming segment (direction `dir_in`,
/// length `len_in`) and an outgoing one, each direction weighted by the inverse of
/// its length; `None` when the two cancel (a reversal).
pub fn blended_tangent(dir_in: f64, len_in: f64, dir_out: f64, len_out: f64) -> Option<f64> {
    let (w_in, w_out) = (1.0 / len_in.max(1e-9), 1.0 / len_out.max(1e-9));
    let x = w_in * dir_in.cos() + w_out * dir_out.cos();
    let y = w_in * dir_in.sin() + w_out * dir_out.sin();
    (x.hypot(y) > 1e-9 * (w_in + w_out)).then(|| y.atan2(x))
}

/// As [`blended_tangent`] with unit direction vectors in and a unit vector out.
pub fn blended_unit_tangent(
    dir_in: (f64, f64),
    len_in: f64,
    dir_out: (f64, f64),
    len_out: f64,
) -> Option<(f64, f64)> {
    let (w_in, w_out) = (1.0 / len_in.max(1e-9), 1.0 / len_out.max(1e-9));
    let x = w_in * dir_in.0 + w_out * dir_out.0;
    let y = w_in * dir_in.1 + w_out * dir_out.1;
    let n = (x * x + y * y).sqrt();
    (n > 1e-9 * (w_in + w_out)).then(|| (x / n, y / n))
}

/// `angle` wrapped into -pi..pi.
pub fn wrap_angle(angle: f64) -> f64 {
    let a = (angle + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU);
    a - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn a_segment_meets_its_ends_with_the_given_tangents() {
        let (p0, p1) = (Point::new(1.0, 2.0), Point::new(3.0, 2.5));
        let s = HermiteSegment::new(p0, 0.3, p1, -0.2, 1.0);
        assert!(s.point(0.0).distance_to(p0) < 1e-12 && s.point(1.0).distance_to(p1) < 1e-12);
        for i in 0..=50 {
            let (vx, vy) = s.velocity(i as f64 / 50.0);
            assert!(vx.hypot(vy) <= s.speed_bound());
        }
        let k = p0.distance_to(p1);
        let (vx, vy) = s.velocity(0.0);
        assert!((vx - 0.3f64.cos() * k).abs() < 1e-12 && (vy - 0.3f64.sin() * k).abs() < 1e-12);
        let (vx, vy) = s.velocity(1.0);
        assert!((vy.atan2(vx) + 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_straight_segment_has_no_turn_and_a_quarter_arc_its_radius() {
        let s = HermiteSegment::new(Point::new(0.0, 0.0), 0.0, Point::new(2.0, 0.0), 0.0, 1.0);
        assert!(s.turn_radius(0.5).is_infinite());
        assert!(s.radius_at_least(100.0, 16));
        // A quarter circle of radius 1 from (1, 0) to (0, 1). With tangents of
        // length 4 tan(pi/8) (the classic cubic arc, dilatation 1.1716 of the chord)
        // the radius stays within 3 % of 1; a smaller dilatation turns more sharply
        // near the ends (thesis 6.3.3), a larger one more sharply in the middle.
        let (a, b) = (Point::new(1.0, 0.0), Point::new(0.0, 1.0));
        let arc = HermiteSegment::new(a, FRAC_PI_2, b, PI, 4.0 * (PI / 8.0).tan() / 2f64.sqrt());
        for i in 0..=20 {
            let r = arc.turn_radius(i as f64 / 20.0);
            assert!((r - 1.0).abs() < 0.03, "t = {}: {r}", i as f64 / 20.0);
        }
        let sharp = HermiteSegment::new(a, FRAC_PI_2, b, PI, 1.0);
        let wide = HermiteSegment::new(a, FRAC_PI_2, b, PI, 1.5);
        assert!(sharp.turn_radius(0.0) < 0.7 && sharp.turn_radius(0.5) > 1.0);
        assert!(wide.turn_radius(0.0) > 1.0 && wide.turn_radius(0.5) < 1.0);
        assert!(arc.radius_at_least(0.97, 32) && !sharp.radius_at_least(0.97, 32));
    }

    #[test]
    fn a_segment_whose_tangents_fight_its_chord_turns_tightly() {
        // Leaving east, arriving at a point due north heading west: a hook.
        let s = HermiteSegment::new(Point::new(0.0, 0.0), 0.0, Point::new(0.0, 0.4), PI, 1.0);
        assert!(!s.radius_at_least(0.45, 32));
    }

    #[test]
    fn the_tangent_leans_to_the_shorter_segment() {
        let t = blended_tangent(0.0, 1.0, FRAC_PI_2, 1.0).unwrap();
        assert!((t - PI / 4.0).abs() < 1e-12);
        let t = blended_tangent(0.0, 0.1, FRAC_PI_2, 1.0).unwrap();
        assert!(t < 0.2, "{t}");
        assert_eq!(blended_tangent(0.0, 1.0, PI, 1.0), None);
        let (x, y) = blended_unit_tangent((1.0, 0.0), 0.1, (0.0, 1.0), 1.0).unwrap();
        assert!((y.atan2(x) - t).abs() < 1e-12 && (x.hypot(y) - 1.0).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + FRAC_PI_2).abs() < 1e-12);
        assert!((wrap_angle(-0.1) + 0.1).abs() < 1e-12);
    }
}

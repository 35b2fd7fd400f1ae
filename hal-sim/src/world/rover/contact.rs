//! Solid objects: the rover's footprint (a rectangle around its wheels) cannot enter
//! an object's (a circle of the object's radius), and each collision is counted.
//!
//! A step whose motion would carry the footprint into an object is cut short where
//! the two touch; the wheels keep turning at their rim speed, so they slip and the
//! encoders count rotation the rover does not travel, as on the real rover pushing
//! against something it cannot move. Motion that takes the footprint away from an
//! object, or along it, goes ahead.
//!
//! A collision begins when the footprint comes within [`TOUCH_M`] of an object it was
//! not touching, and ends only when the gap opens beyond [`RELEASE_M`]: a rover pressed
//! against an object, jittering on rough ground, has one collision, not one per step.

use crate::world::config::ObstacleObject;

/// Gap at or below which the footprint touches an object, metres.
pub(crate) const TOUCH_M: f64 = 0.001;
/// Gap beyond which a touch has ended, metres.
pub(crate) const RELEASE_M: f64 = 0.005;
/// Halvings of a blocked step when finding how much of it the rover can travel:
/// 24 leave less than a micrometre of a step's millimetre.
const BISECTIONS: u32 = 24;

/// The rover's footprint: half its length and half its width, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Footprint {
    pub half_len: f64,
    pub half_wid: f64,
}

/// A pose on the plane: world x, y (metres) and heading (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

impl Footprint {
    /// Signed distance from the footprint at `pose` to the edge of `o`, metres:
    /// negative when they overlap.
    pub fn gap(&self, pose: Pose, o: &ObstacleObject) -> f64 {
        let (s, c) = pose.heading.sin_cos();
        let (dx, dy) = (o.x - pose.x, o.y - pose.y);
        // The object's centre in the rover frame, folded into the first quadrant.
        let (fx, fy) = ((c * dx + s * dy).abs(), (-s * dx + c * dy).abs());
        let (qx, qy) = (fx - self.half_len, fy - self.half_wid);
        // Signed distance of a point to a box: outside, to its nearest point;
        // inside, minus the distance to its nearest side.
        let outside = qx.max(0.0).hypot(qy.max(0.0));
        let inside = qx.max(qy).min(0.0);
        outside + inside - o.radius_m
    }

    /// Whether the footprint may move from `from` to `to` among `objects`: it may not
    /// enter an object it is clear of, nor go deeper into one it already overlaps
    /// (an object placed on the start pose can be backed away from).
    pub fn may_move(&self, from: Pose, to: Pose, objects: &[ObstacleObject]) -> bool {
        objects
            .iter()
            .all(|o| self.gap(to, o) >= self.gap(from, o).min(0.0))
    }
}

/// The largest share of a step (0 to 1) for which `allowed` holds, given that it
/// holds at 0: the whole step if it can be taken, else found by halving.
pub(crate) fn free_share(allowed: impl Fn(f64) -> bool) -> f64 {
    if allowed(1.0) {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if allowed(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Which objects the rover touches and how many collisions each has had.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct Contacts {
    touching: Vec<bool>,
    per_object: Vec<u64>,
    total: u64,
}

impl Contacts {
    /// No contact with any of `n` objects yet.
    pub fn new(n: usize) -> Self {
        Self {
            touching: vec![false; n],
            per_object: vec![0; n],
            total: 0,
        }
    }

    /// Takes in each object's gap after a step; a touch that begins is a collision.
    pub fn update(&mut self, gaps: impl Iterator<Item = f64>) {
        for ((touching, count), gap) in self.touching.iter_mut().zip(&mut self.per_object).zip(gaps)
        {
            if !*touching && gap <= TOUCH_M {
                *touching = true;
                *count += 1;
                self.total += 1;
            } else if *touching && gap > RELEASE_M {
                *touching = false;
            }
        }
    }

    /// Indices of the objects touched now.
    pub fn touching(&self) -> Vec<usize> {
        (0..self.touching.len())
            .filter(|&i| self.touching[i])
            .collect()
    }

    /// Collisions with object `i` since start.
    pub fn of(&self, i: usize) -> u64 {
        self.per_object.get(i).copied().unwrap_or(0)
    }

    /// Collisions with any object since start.
    pub fn total(&self) -> u64 {
        self.total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::config::ObjectKind;

    const FOOTPRINT: Footprint = Footprint {
        half_len: 0.2,
        half_wid: 0.1,
    };

    fn cup(x: f64, y: f64) -> ObstacleObject {
        ObstacleObject {
            kind: ObjectKind::Cup,
            x,
            y,
            radius_m: 0.05,
            height_m: 0.1,
            color: [1, 2, 3],
        }
    }

    fn at(x: f64, y: f64, heading: f64) -> Pose {
        Pose { x, y, heading }
    }

    #[test]
    fn the_gap_is_measured_from_the_nearest_side_or_corner_and_is_negative_inside() {
        let origin = at(0.0, 0.0, 0.0);
        for (o, gap) in [
            (cup(0.5, 0.0), 0.25),  // ahead: 0.5 - 0.2 - 0.05
            (cup(0.0, -0.3), 0.15), // to the right
            (cup(0.23, 0.14), 0.0), // corner: 0.03, 0.04 off, 0.05
            (cup(0.1, 0.0), -0.15), // inside: 0.1 from the front
        ] {
            let got = FOOTPRINT.gap(origin, &o);
            assert!((got - gap).abs() < 1e-12, "{o:?}: {got}, not {gap}");
        }
        // Turned a quarter left, the footprint's length lies along y.
        let turned = FOOTPRINT.gap(at(0.0, 0.0, std::f64::consts::FRAC_PI_2), &cup(0.0, 0.5));
        assert!((turned - 0.25).abs() < 1e-12, "{turned}");
    }

    #[test]
    fn a_move_into_an_object_is_refused_and_a_move_away_from_one_overlapped_is_not() {
        let objects = [cup(0.3, 0.0)];
        assert!(FOOTPRINT.may_move(at(0.0, 0.0, 0.0), at(0.04, 0.0, 0.0), &objects));
        assert!(!FOOTPRINT.may_move(at(0.0, 0.0, 0.0), at(0.06, 0.0, 0.0), &objects));
        assert!(FOOTPRINT.may_move(at(0.1, 0.0, 0.0), at(0.09, 0.0, 0.0), &objects));
        assert!(!FOOTPRINT.may_move(at(0.1, 0.0, 0.0), at(0.11, 0.0, 0.0), &objects));
    }

    #[test]
    fn the_free_share_is_the_whole_step_or_the_edge_found_by_halving() {
        assert_eq!(free_share(|_| true), 1.0);
        let share = free_share(|s| s <= 0.3);
        assert!(share <= 0.3 && 0.3 - share < 1e-6, "{share}");
    }

    #[test]
    fn a_touch_that_lasts_is_one_collision_and_a_new_touch_after_release_is_another() {
        let mut c = Contacts::new(2);
        for gap in [0.01, 0.0005, 0.0, 0.004, 0.0, 0.003] {
            c.update([gap, 1.0].into_iter());
        }
        assert_eq!(
            (c.total(), c.of(0), c.of(1), c.touching()),
            (1, 1, 0, vec![0])
        );
        c.update([0.006, 0.0].into_iter());
        assert_eq!(c.touching(), vec![1]);
        c.update([0.0, 0.0].into_iter());
        assert_eq!((c.total(), c.of(0), c.of(1)), (3, 2, 1));
    }
}

//! From the searched waypoints to the path the rover drives (thesis 6.3.3-6.3.4).
//!
//! The waypoints and their tangents give one Hermite segment each (eq. 6.16); the
//! curve is walked finely, cut into waypoints `waypoint_spacing_m` apart along it,
//! and each waypoint gets a speed: cruise on free cells, slow where the curve passes
//! near an obstacle, and 0 from the first unknown cell on. Before a path is handed
//! out it is checked as the rover will drive it: the broken line through the
//! returned waypoints (from the start) must cross no obstacle or margin cell, and no
//! three consecutive waypoints (with a point behind the start on its heading) may lie
//! on a circle tighter than the minimum turning radius. A path failing either is
//! rejected and the search goes on.

use crate::nav::{Point, Pose};

use super::hermite::HermiteSegment;
use super::plan_grid::{CellClass, PlanGrid};
use super::{PlannedPath, PlannerConfig, Waypoint};

/// Step of the fine walk along the curve, metres.
const WALK_STEP_M: f64 = 0.01;

/// Step of the check along the returned broken line, metres.
const CHECK_STEP_M: f64 = 0.01;

/// Waypoints found by the search with the tangent at each (Figure 6.14).
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// From the start to the last waypoint.
    pub points: Vec<Point>,
    /// Tangent angle at each point, radians: the start heading first.
    pub tangents: Vec<f64>,
}

impl Route {
    /// One Hermite segment between each pair of consecutive points.
    pub fn segments(&self, dilatation: f64) -> Vec<HermiteSegment> {
        self.points
            .windows(2)
            .zip(self.tangents.windows(2))
            .map(|(p, t)| HermiteSegment::new(p[0], t[0], p[1], t[1], dilatation))
            .collect()
    }
}

/// One point of the fine walk.
struct Sample {
    point: Point,
    arc_m: f64,
}

/// What the fine walk found.
struct Walk {
    samples: Vec<Sample>,
    min_radius_m: f64,
}

fn walk(segments: &[HermiteSegment], start: Point) -> Walk {
    let mut samples = vec![Sample {
        point: start,
        arc_m: 0.0,
    }];
    let mut min_radius_m = f64::INFINITY;
    for seg in segments {
        let n = ((seg.chord_m() * 1.6 / WALK_STEP_M).ceil() as usize).max(16);
        for i in 1..=n {
            let t = i as f64 / n as f64;
            let point = seg.point(t);
            let last = samples.last().map_or(start, |s| s.point);
            let step = ((point.x - last.x).powi(2) + (point.y - last.y).powi(2)).sqrt();
            let arc_m = samples.last().map_or(0.0, |s| s.arc_m) + step;
            min_radius_m = min_radius_m.min(seg.turn_radius(t));
            samples.push(Sample { point, arc_m });
        }
    }
    Walk {
        samples,
        min_radius_m,
    }
}

/// The point at arc length `arc`, between fine sample `i` (at or before it) and the
/// next.
fn point_at(samples: &[Sample], i: usize, arc: f64) -> Point {
    let a = &samples[i];
    let Some(b) = samples.get(i + 1) else {
        return a.point;
    };
    let span = b.arc_m - a.arc_m;
    let t = if span > 0.0 {
        ((arc - a.arc_m) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Point::new(
        a.point.x + (b.point.x - a.point.x) * t,
        a.point.y + (b.point.y - a.point.y) * t,
    )
}

/// Radius of the circle through three points (infinite when they are in line).
pub fn circumradius(a: Point, b: Point, c: Point) -> f64 {
    let cross = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if cross.abs() < 1e-15 {
        return f64::INFINITY;
    }
    a.distance_to(b) * b.distance_to(c) * c.distance_to(a) / (2.0 * cross.abs())
}

/// Cuts the curve into waypoints, gives them speeds and checks them; `None` when
/// the result would cross a blocked cell or turn too tightly.
pub(crate) fn build(
    grid: &PlanGrid,
    route: &Route,
    start: Pose,
    config: &PlannerConfig,
    partial: bool,
) -> Option<PlannedPath> {
    let segments = route.segments(config.dilatation);
    let walk = walk(&segments, start.position());
    let length_m = walk.samples.last().map_or(0.0, |s| s.arc_m);
    let spacing = config.waypoint_spacing_m;

    // Waypoints at every `spacing` of arc length, placed between the two fine
    // samples around it; the end replaces a mark less than half a spacing before it,
    // so the last step is not tiny.
    let mut marks: Vec<f64> = Vec::new();
    let mut next = spacing;
    while next < length_m - 0.5 * spacing {
        marks.push(next);
        next += spacing;
    }
    if length_m > 0.0 {
        marks.push(length_m);
    }

    let mut waypoints = Vec::with_capacity(marks.len());
    let mut stopped = false;
    let mut closest: Option<f64> = None;
    // Samples beyond the grid's eager distance reach.
    let mut far: Vec<Point> = Vec::new();
    let mut i = 0;
    for &arc in &marks {
        let mut near = false;
        // Every fine sample up to this mark belongs to the stretch towards it.
        while i + 1 < walk.samples.len() && walk.samples[i + 1].arc_m <= arc {
            i += 1;
            let p = walk.samples[i].point;
            stopped |= grid.class_at(p) == Some(CellClass::Unknown);
            let c = match grid.near_clearance_at(p) {
                None => continue,
                Some(Ok(c)) => c,
                // Farther than the reach, and the reach is not "near": only the
                // closest approach may still need it, if nothing comes closer.
                Some(Err(reach)) if reach >= config.slow_clearance_m => {
                    far.push(p);
                    continue;
                }
                Some(Err(_)) => grid.clearance_at(p).unwrap_or(f64::INFINITY),
            };
            closest = Some(closest.map_or(c, |v: f64| v.min(c)));
            near |= c < config.slow_clearance_m;
        }
        let speed_mps = match (stopped, near) {
            (true, _) => 0.0,
            (false, true) => config.slow_speed_mps,
            (false, false) => config.cruise_speed_mps,
        };
        let p = point_at(&walk.samples, i, arc);
        waypoints.push(Waypoint {
            x: p.x,
            y: p.y,
            speed_mps,
        });
    }

    // A far sample is farther than every near one, so it matters only when no
    // sample was near.
    if closest.is_none() {
        closest = far
            .iter()
            .filter_map(|&p| grid.clearance_at(p))
            .min_by(f64::total_cmp);
    }
    let path = PlannedPath {
        waypoints,
        length_m,
        partial,
        closest_approach_m: closest,
        elapsed_ms: 0.0,
        min_turn_radius_m: walk.min_radius_m.is_finite().then_some(walk.min_radius_m),
        expansions: 0,
        dense_retry: false,
    };
    drivable(grid, &path, start, config).then_some(path)
}

/// The checks of the returned path as the rover will drive it: broken line on
/// passable cells, no three waypoints on a circle under the minimum radius.
pub fn drivable(grid: &PlanGrid, path: &PlannedPath, start: Pose, config: &PlannerConfig) -> bool {
    let spacing = config.waypoint_spacing_m;
    let (sin, cos) = start.heading.sin_cos();
    let behind = Point::new(start.x - cos * spacing, start.y - sin * spacing);
    let mut points = vec![behind, start.position()];
    points.extend(path.waypoints.iter().map(|w| Point::new(w.x, w.y)));
    let clear = points[1..]
        .windows(2)
        .all(|w| grid.line_passable(w[0], w[1], CHECK_STEP_M, config.unknown_traversable));
    let round = points
        .windows(3)
        .all(|w| circumradius(w[0], w[1], w[2]) >= config.min_turn_radius_m);
    clear && round
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::plan_grid::Occupancy;

    fn open_grid(unknown_from_x: Option<usize>, obstacle: Option<(usize, usize)>) -> PlanGrid {
        let (w, h) = (100, 40);
        let mut occ = vec![Occupancy::Free; w * h];
        for y in 0..h {
            for x in 0..w {
                if unknown_from_x.is_some_and(|u| x >= u) {
                    occ[y * w + x] = Occupancy::Unknown;
                }
            }
        }
        if let Some((x, y)) = obstacle {
            occ[y * w + x] = Occupancy::Obstacle;
        }
        PlanGrid::from_occupancy(w, h, 0.05, Point::new(0.0, 0.0), &occ, 2).unwrap()
    }

    fn straight(from: Point, to: Point) -> Route {
        let a = (to.y - from.y).atan2(to.x - from.x);
        Route {
            points: vec![from, to],
            tangents: vec![a, a],
        }
    }

    fn start_at(p: Point) -> Pose {
        Pose {
            x: p.x,
            y: p.y,
            heading: 0.0,
        }
    }

    #[test]
    fn a_straight_route_is_cut_every_spacing_and_ends_at_the_goal() {
        let g = open_grid(None, None);
        let (a, b) = (Point::new(0.5, 1.0), Point::new(4.0, 1.0));
        let path = build(
            &g,
            &straight(a, b),
            start_at(a),
            &PlannerConfig::default(),
            false,
        )
        .unwrap();
        assert!((path.length_m - 3.5).abs() < 1e-6);
        let n = path.waypoints.len();
        assert_eq!(n, 23, "3.5 m / 0.15 m = 23.3: 22 marks and the goal");
        let last = path.waypoints[n - 1];
        assert!((last.x - 4.0).abs() < 1e-9 && (last.y - 1.0).abs() < 1e-9);
        for pair in path.waypoints.windows(2) {
            let d = (pair[1].x - pair[0].x).hypot(pair[1].y - pair[0].y);
            assert!((0.14..=0.23).contains(&d), "{d}");
        }
        assert!(path.waypoints.iter().all(|w| w.speed_mps == 0.08));
        assert_eq!(path.closest_approach_m, None);
        assert_eq!(path.min_turn_radius_m, None);
    }

    #[test]
    fn the_speed_drops_near_an_obstacle_and_stops_at_unknown_ground() {
        // Obstacle 6 cells (0.30 m) to the side of the line around x = 1.5 m; the
        // ground is unknown from x = 3 m.
        let g = open_grid(Some(60), Some((30, 26)));
        let (a, b) = (Point::new(0.5, 1.0), Point::new(4.0, 1.0));
        let path = build(
            &g,
            &straight(a, b),
            start_at(a),
            &PlannerConfig::default(),
            false,
        )
        .unwrap();
        let speed_at = |x: f64| {
            path.waypoints
                .iter()
                .find(|w| w.x >= x)
                .map(|w| w.speed_mps)
                .unwrap()
        };
        assert_eq!(speed_at(0.6), 0.08);
        assert_eq!(speed_at(1.5), 0.04);
        assert_eq!(speed_at(2.5), 0.08);
        assert_eq!(speed_at(3.05), 0.0);
        assert_eq!(speed_at(4.0), 0.0);
        let closest = path.closest_approach_m.unwrap();
        assert!((closest - 0.30).abs() < 1e-6, "{closest}");
    }

    #[test]
    fn a_route_through_a_margin_cell_or_a_hook_is_not_drivable() {
        let g = open_grid(None, Some((40, 20)));
        let (a, b) = (Point::new(0.5, 1.0), Point::new(4.0, 1.0));
        assert!(
            build(
                &g,
                &straight(a, b),
                start_at(a),
                &PlannerConfig::default(),
                false
            )
            .is_none()
        );
        // Leaving east, then straight back west: a cusp.
        let hook = Route {
            points: vec![Point::new(1.0, 0.5), Point::new(1.0, 0.8)],
            tangents: vec![0.0, std::f64::consts::PI],
        };
        let g = open_grid(None, None);
        assert!(
            build(
                &g,
                &hook,
                start_at(Point::new(1.0, 0.5)),
                &PlannerConfig::default(),
                false
            )
            .is_none()
        );
    }

    #[test]
    fn three_points_on_a_circle_give_its_radius() {
        let on = |a: f64| Point::new(2.0 * a.cos(), 2.0 * a.sin());
        assert!((circumradius(on(0.1), on(0.5), on(1.4)) - 2.0).abs() < 1e-9);
        assert!(
            circumradius(
                Point::new(0.0, 0.0),
                Point::new(1.0, 0.0),
                Point::new(2.0, 0.0)
            )
            .is_infinite()
        );
    }
}

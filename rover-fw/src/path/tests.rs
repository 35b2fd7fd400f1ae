//! Planner tests on maze-like maps: what comes back must be drivable (no blocked
//! cell crossed, no turn under the minimum radius), close to the shortest grid path,
//! and must respect the margin, the start heading and the time budget.

use std::cell::Cell;
use std::f64::consts::FRAC_PI_2;
use std::time::Duration;

use pathfinding::prelude::dijkstra;

use super::schedule::circumradius;
use super::*;

const RES: f64 = 0.05;

/// A map under construction, in cells.
struct Maze {
    width: usize,
    height: usize,
    occupancy: Vec<Occupancy>,
}

impl Maze {
    fn new(width_m: f64, height_m: f64) -> Self {
        let (width, height) = (
            (width_m / RES).round() as usize,
            (height_m / RES).round() as usize,
        );
        Self {
            width,
            height,
            occupancy: vec![Occupancy::Free; width * height],
        }
    }

    /// Marks the box from (x0, y0) to (x1, y1) metres (cells whose centre is inside).
    fn fill(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, what: Occupancy) -> &mut Self {
        for y in 0..self.height {
            for x in 0..self.width {
                let (cx, cy) = ((x as f64 + 0.5) * RES, (y as f64 + 0.5) * RES);
                if (x0..x1).contains(&cx) && (y0..y1).contains(&cy) {
                    self.occupancy[y * self.width + x] = what;
                }
            }
        }
        self
    }

    fn wall(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) -> &mut Self {
        self.fill(x0, y0, x1, y1, Occupancy::Obstacle)
    }

    /// Walls round the edge, one cell thick.
    fn border(&mut self) -> &mut Self {
        let (w, h) = (self.width as f64 * RES, self.height as f64 * RES);
        self.wall(0.0, 0.0, w, RES)
            .wall(0.0, h - RES, w, h)
            .wall(0.0, 0.0, RES, h)
            .wall(w - RES, 0.0, w, h)
    }

    fn grid(&self, margin: u32) -> PlanGrid {
        PlanGrid::from_occupancy(
            self.width,
            self.height,
            RES,
            Point::new(0.0, 0.0),
            &self.occupancy,
            margin,
        )
        .unwrap()
    }
}

/// Thesis Figure 6.17: a wall across the room with an 11-cell (55 cm) passage
/// at x = 3.70..4.25 m and a 1 m gap at x = 6.0..7.0 m.
fn figure_6_17() -> Maze {
    let mut m = Maze::new(8.0, 6.0);
    m.border()
        .wall(0.0, 3.0, 3.70, 3.10)
        .wall(4.25, 3.0, 6.0, 3.10)
        .wall(7.0, 3.0, 8.0, 3.10);
    m
}

/// Offset walls the path has to weave through.
fn chicane() -> Maze {
    let mut m = Maze::new(8.0, 5.0);
    m.border()
        .wall(1.8, 0.0, 1.9, 3.2)
        .wall(3.8, 1.8, 3.9, 5.0)
        .wall(5.8, 0.0, 5.9, 3.2)
        .wall(2.7, 3.9, 3.0, 4.2);
    m
}

/// A clock that never moves: budgets never run out.
fn frozen() -> impl Fn() -> Duration {
    || Duration::ZERO
}

/// A clock that moves `step` each time it is read.
fn ticking(step: Duration) -> impl Fn() -> Duration {
    let t = Cell::new(Duration::ZERO);
    move || {
        let now = t.get();
        t.set(now + step);
        now
    }
}

fn pose(x: f64, y: f64, heading: f64) -> Pose {
    Pose { x, y, heading }
}

fn request(start: Pose, goal: Point) -> PlanRequest {
    PlanRequest {
        start,
        goal,
        budget: Duration::from_secs(1),
    }
}

fn plan_on(grid: &PlanGrid, start: Pose, goal: Point) -> PlannedPath {
    plan(
        grid,
        &request(start, goal),
        &PlannerConfig::default(),
        &frozen(),
    )
    .unwrap()
}

fn points(start: Pose, path: &PlannedPath) -> Vec<Point> {
    let mut p = vec![start.position()];
    p.extend(path.waypoints.iter().map(|w| Point::new(w.x, w.y)));
    p
}

/// Every 5 mm along the broken line through the waypoints is on a free or unknown
/// cell (checked here independently of the planner's own check).
fn assert_clear(grid: &PlanGrid, start: Pose, path: &PlannedPath) {
    for w in points(start, path).windows(2) {
        let n = (w[0].distance_to(w[1]) / 0.005).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n.max(1) as f64;
            let p = Point::new(
                w[0].x + (w[1].x - w[0].x) * t,
                w[0].y + (w[1].y - w[0].y) * t,
            );
            let class = grid.class_at(p);
            assert!(
                matches!(class, Some(CellClass::Free | CellClass::Unknown)),
                "({:.3}, {:.3}) is {class:?}",
                p.x,
                p.y
            );
        }
    }
}

/// No three consecutive points (a point behind the start on its heading first)
/// lie on a circle under 0.45 m, and the curve's own radius agrees.
fn assert_round(start: Pose, path: &PlannedPath) {
    let behind = Point::new(
        start.x - 0.15 * start.heading.cos(),
        start.y - 0.15 * start.heading.sin(),
    );
    let mut p = vec![behind];
    p.extend(points(start, path));
    for w in p.windows(3) {
        let r = circumradius(w[0], w[1], w[2]);
        assert!(
            r >= 0.45,
            "turn of radius {r:.3} m at ({:.2}, {:.2})",
            w[1].x,
            w[1].y
        );
    }
    if let Some(r) = path.min_turn_radius_m {
        assert!(r >= 0.45, "curve radius {r}");
    }
}

/// Waypoints are 15 cm apart along the curve (a little less as the crow flies on
/// a turn); the last step, to the goal, is 7.5 to 22.5 cm.
fn assert_spacing(path: &PlannedPath, start: Pose) {
    let p = points(start, path);
    for (i, w) in p.windows(2).enumerate() {
        let d = w[0].distance_to(w[1]);
        let range = if i + 2 == p.len() {
            0.07..=0.23
        } else {
            0.14..=0.1501
        };
        assert!(range.contains(&d), "waypoints {d:.3} m apart");
    }
}

/// Shortest 8-connected path over unblocked cells (no corner cutting), metres.
fn grid_shortest(grid: &PlanGrid, from: Point, to: Point) -> f64 {
    let start = grid.cell_of(from).unwrap();
    let goal = grid.cell_of(to).unwrap();
    let free = |x: i64, y: i64| x >= 0 && y >= 0 && !grid.is_blocked(x as usize, y as usize);
    let (_, cost) = dijkstra(
        &start,
        |&(x, y)| {
            let (x, y) = (x as i64, y as i64);
            let mut next = Vec::with_capacity(8);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (nx, ny) = (x + dx, y + dy);
                let diagonal = dx != 0 && dy != 0;
                if free(nx, ny) && (!diagonal || (free(x + dx, y) && free(x, y + dy))) {
                    let cost = if diagonal { 1414 } else { 1000 };
                    next.push(((nx as usize, ny as usize), cost));
                }
            }
            next
        },
        |&c| c == goal,
    )
    .expect("the grid has a path");
    cost as f64 / 1000.0 * RES
}

/// The checks every returned full path must pass.
fn assert_good(grid: &PlanGrid, start: Pose, goal: Point, path: &PlannedPath) {
    assert!(!path.partial);
    let last = path.waypoints.last().unwrap();
    assert!(Point::new(last.x, last.y).distance_to(goal) < 1e-6);
    assert_clear(grid, start, path);
    assert_round(start, path);
    assert_spacing(path, start);
    let shortest = grid_shortest(grid, start.position(), goal);
    assert!(
        path.length_m <= 1.10 * shortest,
        "length {:.2} m, grid shortest {shortest:.2} m",
        path.length_m
    );
}

/// The x where the path crosses the line y = `y`.
fn crossing_x(start: Pose, path: &PlannedPath, y: f64) -> f64 {
    let p = points(start, path);
    let w = p
        .windows(2)
        .find(|w| (w[0].y - y) * (w[1].y - y) <= 0.0)
        .expect("the path crosses the wall line");
    w[0].x + (w[1].x - w[0].x) * (y - w[0].y) / (w[1].y - w[0].y)
}

#[test]
fn an_open_room_gives_a_straight_path_of_the_straight_distance() {
    let mut m = Maze::new(6.0, 4.0);
    let grid = m.border().grid(4);
    let (start, goal) = (pose(0.5, 2.0, 0.0), Point::new(5.5, 2.0));
    let path = plan_on(&grid, start, goal);
    assert_good(&grid, start, goal, &path);
    assert!((path.length_m - 5.0).abs() < 0.05, "{}", path.length_m);
    assert!(path.waypoints.iter().all(|w| (w.y - 2.0).abs() < 0.03));
    assert!(path.waypoints.iter().all(|w| w.speed_mps == 0.08));
}

#[test]
fn a_four_cell_margin_goes_through_the_narrow_passage_of_figure_6_17() {
    let grid = figure_6_17().grid(4);
    let (start, goal) = (pose(4.0, 1.0, FRAC_PI_2), Point::new(4.0, 5.0));
    let path = plan_on(&grid, start, goal);
    assert_good(&grid, start, goal, &path);
    let x = crossing_x(start, &path, 3.05);
    assert!((3.70..4.25).contains(&x), "crossed the wall at x = {x:.2}");
    // Cells of the passage are 4-5 cells from its sides: slow, not stopped.
    assert!(path.waypoints.iter().any(|w| w.speed_mps == 0.04));
    assert!(path.waypoints.iter().all(|w| w.speed_mps > 0.0));
    let closest = path.closest_approach_m.unwrap();
    assert!((0.20..0.30).contains(&closest), "{closest}");
}

#[test]
fn a_six_cell_margin_closes_the_passage_and_the_path_goes_round() {
    let grid = figure_6_17().grid(6);
    let (start, goal) = (pose(4.0, 1.0, FRAC_PI_2), Point::new(4.0, 5.0));
    let path = plan_on(&grid, start, goal);
    assert_good(&grid, start, goal, &path);
    let x = crossing_x(start, &path, 3.05);
    assert!((6.0..7.0).contains(&x), "crossed the wall at x = {x:.2}");
    let narrow = plan_on(&figure_6_17().grid(4), start, goal);
    assert!(path.length_m > narrow.length_m + 1.0);
}

#[test]
fn a_chicane_is_threaded_within_ten_percent_of_the_shortest_grid_path() {
    // Three reversals in 8 m: the 16 default rays turn too coarsely here (about 14 %
    // over the grid path); 24 rays, or half steps, thread it.
    let grid = chicane().grid(4);
    let (start, goal) = (pose(0.6, 0.8, 0.0), Point::new(7.4, 4.2));
    for config in [
        PlannerConfig {
            directions: 24,
            ..PlannerConfig::default()
        },
        PlannerConfig {
            half_steps: true,
            window_cells: 16,
            ..PlannerConfig::default()
        },
    ] {
        let path = plan(&grid, &request(start, goal), &config, &frozen()).unwrap();
        assert_good(&grid, start, goal, &path);
    }
}

#[test]
fn plain_a_star_and_the_weighted_default_find_paths_of_nearly_one_length() {
    let grid = figure_6_17().grid(6);
    let (start, goal) = (pose(4.0, 1.0, FRAC_PI_2), Point::new(4.0, 5.0));
    let weighted = plan_on(&grid, start, goal);
    let exact = PlannerConfig {
        heuristic_weight: 1.0,
        ..PlannerConfig::default()
    };
    let optimal = plan(&grid, &request(start, goal), &exact, &frozen()).unwrap();
    assert_good(&grid, start, goal, &optimal);
    assert!(weighted.length_m <= 1.2 * optimal.length_m);
    assert!(
        weighted.length_m >= optimal.length_m - 0.05,
        "A* proper is never beaten by much"
    );
    assert!(weighted.expansions < optimal.expansions);
}

#[test]
fn a_goal_behind_the_rover_gives_a_turn_it_can_drive() {
    let mut m = Maze::new(6.0, 4.0);
    let grid = m.border().grid(4);
    let start = pose(3.5, 2.0, 0.0);
    for goal in [
        Point::new(2.0, 2.0),
        Point::new(3.0, 2.6),
        Point::new(3.5, 1.2),
    ] {
        let path = plan_on(&grid, start, goal);
        assert_clear(&grid, start, &path);
        assert_round(start, &path);
        // The first step leaves along the heading (a 0.45 m turn bends 0.15 m of
        // travel by at most 0.15 / 0.9 rad).
        let first = path.waypoints[0];
        let bearing = (first.y - start.y).atan2(first.x - start.x);
        assert!(
            bearing.abs() <= 0.17,
            "first step at {bearing:.3} rad for {goal:?}"
        );
        assert!(path.length_m > start.position().distance_to(goal));
    }
}

#[test]
fn scattered_obstacles_give_clear_round_and_short_paths() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for _ in 0..4 {
        let mut m = Maze::new(8.0, 8.0);
        m.border();
        for _ in 0..14 {
            let (x, y) = (rng.random_range(1.5..6.5), rng.random_range(1.5..6.5));
            let (w, h) = (rng.random_range(0.1..0.5), rng.random_range(0.1..0.5));
            m.wall(x, y, x + w, y + h);
        }
        let grid = m.grid(4);
        let (start, goal) = (pose(0.6, 0.6, 0.7), Point::new(7.3, 7.3));
        let path = plan_on(&grid, start, goal);
        assert_good(&grid, start, goal, &path);
    }
}

#[test]
fn when_the_budget_runs_out_the_best_partial_path_comes_back_marked() {
    let grid = figure_6_17().grid(6);
    let (start, goal) = (pose(4.0, 1.0, FRAC_PI_2), Point::new(4.0, 5.0));
    let req = PlanRequest {
        budget: Duration::from_millis(40),
        ..request(start, goal)
    };
    let clock = ticking(Duration::from_millis(1));
    let path = plan(&grid, &req, &PlannerConfig::default(), &clock).unwrap();
    assert!(path.partial);
    assert!(path.elapsed_ms >= 40.0);
    assert!(!path.waypoints.is_empty());
    let end = path.waypoints.last().unwrap();
    assert!(Point::new(end.x, end.y).distance_to(goal) < start.position().distance_to(goal) - 0.5);
    assert_clear(&grid, start, &path);
    assert_round(start, &path);
    // Same clock, same answer.
    let again = plan(
        &grid,
        &req,
        &PlannerConfig::default(),
        &ticking(Duration::from_millis(1)),
    )
    .unwrap();
    assert_eq!(path, again);
    // No time at all: the rover stays where it is.
    let none = PlanRequest {
        budget: Duration::ZERO,
        ..req
    };
    let stay = plan(&grid, &none, &PlannerConfig::default(), &frozen()).unwrap();
    assert!(stay.partial && stay.waypoints.is_empty() && stay.length_m == 0.0);
}

#[test]
fn unknown_ground_is_crossed_at_speed_zero_or_refused_when_not_traversable() {
    let mut m = Maze::new(6.0, 4.0);
    m.border().fill(3.0, 0.05, 4.0, 3.95, Occupancy::Unknown);
    let grid = m.grid(4);
    let (start, goal) = (pose(0.5, 2.0, 0.0), Point::new(5.5, 2.0));
    let path = plan_on(&grid, start, goal);
    assert_clear(&grid, start, &path);
    let first_stop = path
        .waypoints
        .iter()
        .position(|w| w.speed_mps == 0.0)
        .unwrap();
    assert!((3.0..3.2).contains(&path.waypoints[first_stop].x));
    assert!(
        path.waypoints[first_stop..]
            .iter()
            .all(|w| w.speed_mps == 0.0)
    );
    assert!(
        path.waypoints[..first_stop]
            .iter()
            .all(|w| w.speed_mps > 0.0)
    );
    let config = PlannerConfig {
        unknown_traversable: false,
        ..PlannerConfig::default()
    };
    let err = plan(&grid, &request(start, goal), &config, &frozen()).unwrap_err();
    assert!(matches!(err, PlanError::NoPath { .. }), "{err}");
    let err = plan(
        &grid,
        &request(start, Point::new(3.5, 2.0)),
        &config,
        &frozen(),
    )
    .unwrap_err();
    assert_eq!(err, PlanError::GoalBlocked);
}

#[test]
fn blocked_outside_and_unreachable_ends_are_errors_that_say_so() {
    let mut m = Maze::new(6.0, 4.0);
    m.border().wall(4.0, 0.0, 4.1, 4.0);
    let grid = m.grid(4);
    let cfg = PlannerConfig::default();
    let start = pose(1.0, 2.0, 0.0);
    let cases = [
        (start, Point::new(5.0, 2.0), "no path to the goal"),
        (start, Point::new(4.05, 2.0), "goal is on an obstacle"),
        (start, Point::new(4.25, 2.0), "goal is on an obstacle"),
        (start, Point::new(9.0, 2.0), "goal is outside"),
        (
            pose(0.1, 2.0, 0.0),
            Point::new(2.0, 2.0),
            "start is on an obstacle",
        ),
        (
            pose(-1.0, 2.0, 0.0),
            Point::new(2.0, 2.0),
            "start is outside",
        ),
        (
            pose(1.0, 2.0, f64::NAN),
            Point::new(2.0, 2.0),
            "start is outside",
        ),
    ];
    for (start, goal, text) in cases {
        let err = plan(&grid, &request(start, goal), &cfg, &frozen()).unwrap_err();
        assert!(err.to_string().contains(text), "{text:?} not in {err}");
    }
    let here = plan(
        &grid,
        &request(start, Point::new(1.01, 2.0)),
        &cfg,
        &frozen(),
    )
    .unwrap();
    assert!(!here.partial && here.waypoints.is_empty() && here.length_m == 0.0);
    let bad = PlannerConfig {
        min_turn_radius_m: 0.0,
        ..cfg
    };
    let err = plan(
        &grid,
        &request(start, Point::new(2.0, 2.0)),
        &bad,
        &frozen(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("min_turn_radius_m"), "{err}");
}

#[test]
fn a_path_on_the_rovers_own_map_serialises_with_the_named_fields() {
    use crate::perception::{CellIndex, GridMap, MapConfig};
    let mut map = GridMap::new(MapConfig::default()).unwrap();
    for x in -20..120 {
        for y in -20..60 {
            let obstacle = (40..44).contains(&x) && (0..30).contains(&y);
            map.update(CellIndex::new(x, y), if obstacle { 0.9 } else { 0.05 })
                .unwrap();
        }
    }
    let (start, goal) = (pose(0.5, 1.0, 0.0), Point::new(5.0, 1.0));
    let grid = PlanGrid::around(&map, start.position(), goal, 1.5).unwrap();
    let path = plan_on(&grid, start, goal);
    assert_clear(&grid, start, &path);
    assert_round(start, &path);
    // The wall spans y = 0..1.5 m at x = 2.0..2.2 m: the path goes over its top.
    assert!(path.waypoints.iter().any(|w| w.y > 1.5 + 0.2));
    let json = serde_json::to_value(&path).unwrap();
    for key in [
        "waypoints",
        "length_m",
        "partial",
        "closest_approach_m",
        "elapsed_ms",
    ] {
        assert!(json.get(key).is_some(), "{key} missing");
    }
    let w = &json["waypoints"][0];
    assert!(w["x"].is_f64() && w["y"].is_f64() && w["speed_mps"].is_f64());
}

#[test]
fn a_path_far_from_every_obstacle_still_reports_its_closest_approach() {
    // Walls 2 m and more from the whole path: past the distance the grid works out
    // for every cell when built, so the closest approach comes from the on-demand
    // exact distance. The goal's cell is 39 cells (1.95 m) from the right wall.
    let mut m = Maze::new(10.0, 6.0);
    let grid = m.border().grid(4);
    let (start, goal) = (pose(2.0, 3.0, 0.0), Point::new(8.0, 3.0));
    let path = plan_on(&grid, start, goal);
    assert_good(&grid, start, goal, &path);
    let closest = path.closest_approach_m.expect("the room has walls");
    assert!((closest - 1.95).abs() < 1e-9, "{closest}");
    assert!(path.waypoints.iter().all(|w| w.speed_mps == 0.08));
}

/// A 5 m x 5 m cut of the timing bench's room (seed 2024) round one start that
/// used to give "no path": boxes as (x0, y0, x1, y1) cells, end exclusive.
fn bench_cut_facing_a_box() -> Maze {
    const BOXES: [(u32, u32, u32, u32); 12] = [
        (68, 78, 76, 86),
        (64, 11, 73, 17),
        (49, 49, 56, 53),
        (97, 20, 100, 28),
        (73, 77, 77, 86),
        (34, 1, 44, 3),
        (87, 34, 93, 42),
        (91, 90, 100, 100),
        (23, 46, 33, 57),
        (77, 65, 85, 71),
        (50, 21, 61, 27),
        (23, 83, 30, 86),
    ];
    let mut m = Maze::new(5.0, 5.0);
    let at = |c: u32| f64::from(c) * RES;
    for (x0, y0, x1, y1) in BOXES {
        m.wall(at(x0), at(y0), at(x1), at(y1));
    }
    m
}

#[test]
fn a_start_facing_a_box_close_ahead_still_gets_a_drivable_path() {
    // The rover faces east along the grid A*'s way, 0.7 m short of the margin
    // round a box; the goal is past the box. With the default candidates alone
    // the queue empties after 21 expansions ("no path"); the retry with denser
    // candidates near the start finds the way round.
    let grid = bench_cut_facing_a_box().grid(4);
    let (start, goal) = (pose(2.525, 4.425, 0.0), Point::new(4.725, 3.725));
    let path = plan(
        &grid,
        &request(start, goal),
        &PlannerConfig::default(),
        &frozen(),
    )
    .expect("the way round the box is drivable");
    assert!(!path.partial);
    let last = path.waypoints.last().unwrap();
    assert!(Point::new(last.x, last.y).distance_to(goal) < 1e-6);
    assert_clear(&grid, start, &path);
    assert_round(start, &path);
    assert_spacing(&path, start);
    assert!(path.dense_retry);
}

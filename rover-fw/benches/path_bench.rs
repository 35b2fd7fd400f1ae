//! Navigation timing figures, printed: re-planning on a 20 m x 20 m map at 5 cm
//! cells with scattered obstacles, side by side with the `pathfinding` crate's A* on
//! the same occupancy grid. Times are the thread's CPU time (the machine may be
//! shared), in milliseconds. Run with `cargo bench -p rover-fw --bench path_bench`;
//! detection and map update per frame are `perception_bench`'s.
//!
//! Both planners get the same start/goal pairs on the same cells, blocked where an
//! obstacle cell's centre is within the margin.
//! A "no path" is checked against a forward-only search on arcs of the
//! minimum radius (untimed): the grid A* ignores the heading, so a start facing
//! a wall may have a grid path and no drivable one. Each pair is timed twice:
//! - the start moved, the map unchanged: ours is `plan` on a built `PlanGrid` (the
//!   wall-aware goal-distance field, the search with its line and curve checks, the
//!   resampling and the speed schedule); theirs is `astar` on a built bitmap of
//!   blocked cells (8-connected, no corner cutting, octile heuristic);
//! - after a map change, each rebuilding what it searches from the occupancy first:
//!   ours `PlanGrid::from_occupancy` (exact Euclidean distance transform, margin,
//!   clearance and free-radius tables) then `plan`; theirs the margin bitmap (a disk
//!   stamped around every obstacle cell on an obstacle's edge) then `astar`.

mod common;

use std::time::Duration;

use pathfinding::prelude::astar;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use rover_fw::nav::{Point, Pose};
use rover_fw::path::{Occupancy, PlanGrid, PlanRequest, PlannerConfig, plan};

use common::{cpu_ms, cpu_now, load_average, pct, summary};

const RES: f64 = 0.05;
const SIDE: usize = 400;
const MARGIN: u32 = 4;
const TRIALS: usize = 500;

/// A 20 m x 20 m room at 5 cm with scattered boxes and a few short walls.
fn scattered_room(rng: &mut ChaCha8Rng) -> Vec<Occupancy> {
    let mut occ = vec![Occupancy::Free; SIDE * SIDE];
    let mut fill = |x0: usize, y0: usize, w: usize, h: usize| {
        for y in y0..(y0 + h).min(SIDE) {
            for x in x0..(x0 + w).min(SIDE) {
                occ[y * SIDE + x] = Occupancy::Obstacle;
            }
        }
    };
    for _ in 0..160 {
        let (x, y) = (rng.random_range(0..SIDE), rng.random_range(0..SIDE));
        fill(x, y, rng.random_range(2..12), rng.random_range(2..12));
    }
    for _ in 0..12 {
        let (x, y) = (rng.random_range(0..SIDE), rng.random_range(0..SIDE));
        if rng.random_bool(0.5) {
            fill(x, y, rng.random_range(20..60), 2);
        } else {
            fill(x, y, 2, rng.random_range(20..60));
        }
    }
    occ
}

/// The blocked cells the `pathfinding` A* searches, built from the occupancy as
/// such a planner would: a disk of the margin radius stamped round every obstacle
/// cell with a non-obstacle neighbour (the nearest obstacle cell of any other cell
/// is one of those).
fn margin_bitmap(occ: &[Occupancy], margin: u32) -> Vec<bool> {
    let m = margin as i64;
    let disk: Vec<(i64, i64)> = (-m..=m)
        .flat_map(|dy| (-m..=m).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| dx * dx + dy * dy <= m * m)
        .collect();
    let side = SIDE as i64;
    let obstacle = |x: i64, y: i64| {
        (0..side).contains(&x)
            && (0..side).contains(&y)
            && occ[(y * side + x) as usize] == Occupancy::Obstacle
    };
    let mut blocked = vec![false; SIDE * SIDE];
    for y in 0..side {
        for x in 0..side {
            if !obstacle(x, y) {
                continue;
            }
            blocked[(y * side + x) as usize] = true;
            let edge = !(obstacle(x + 1, y)
                && obstacle(x - 1, y)
                && obstacle(x, y + 1)
                && obstacle(x, y - 1));
            if !edge {
                continue;
            }
            for &(dx, dy) in &disk {
                let (nx, ny) = (x + dx, y + dy);
                if (0..side).contains(&nx) && (0..side).contains(&ny) {
                    blocked[(ny * side + nx) as usize] = true;
                }
            }
        }
    }
    blocked
}

/// The `pathfinding` crate's A* on the blocked cells: 8-connected, no corner
/// cutting, octile heuristic; returns the path length in metres and the direction
/// from the start to the path's cell 10 cells on.
fn grid_astar(grid: &PlanGrid, blocked: &[bool], from: Point, to: Point) -> Option<(f64, f64)> {
    let start = grid.cell_of(from)?;
    let goal = grid.cell_of(to)?;
    let side = SIDE as i64;
    let free = |x: i64, y: i64| {
        (0..side).contains(&x) && (0..side).contains(&y) && !blocked[(y * side + x) as usize]
    };
    let (cells, cost) = astar(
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
                    next.push((
                        (nx as usize, ny as usize),
                        if diagonal { 1414u32 } else { 1000 },
                    ));
                }
            }
            next
        },
        |&(x, y)| {
            let (dx, dy) = (x.abs_diff(goal.0) as u32, y.abs_diff(goal.1) as u32);
            1000 * dx.max(dy) + 414 * dx.min(dy)
        },
        |&c| c == goal,
    )?;
    let ahead = cells[cells.len().min(11) - 1];
    let direction = (ahead.1 as f64 - start.1 as f64).atan2(ahead.0 as f64 - start.0 as f64);
    Some((f64::from(cost) / 1000.0 * RES, direction))
}

/// Whether a forward-only rover can drive from `start` to within 15 cm of `goal`
/// on arcs of at least 1.05 x the minimum turning radius and straight lines, all
/// on free cells: a best-first search over 5 cm moves (straight, full left, full
/// right), one state kept per cell and 5 degree heading bin. A path it finds is
/// drivable (so a "no path" from the planner there is false); not finding one
/// within its state budget is strong evidence, not proof, that none exists.
fn drivable_reference(grid: &PlanGrid, start: Pose, goal: Point, radius_m: f64) -> bool {
    use std::cmp::Reverse;
    use std::collections::{BinaryHeap, HashSet};
    const STEP_M: f64 = 0.05;
    const BINS: f64 = 72.0;
    const MAX_STATES: usize = 2_000_000;
    let free = |p: Point| {
        matches!(
            grid.class_at(p),
            Some(rover_fw::path::CellClass::Free | rover_fw::path::CellClass::Unknown)
        )
    };
    let key = |x: f64, y: f64, h: f64| {
        let b = (h.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU * BINS) as u64;
        ((x / RES) as u64) << 32 | ((y / RES) as u64) << 8 | b
    };
    let d = |x: f64, y: f64| Point::new(x, y).distance_to(goal);
    let mut seen = HashSet::new();
    let mut open = BinaryHeap::new();
    let mut states = vec![(start.x, start.y, start.heading)];
    open.push(Reverse(((d(start.x, start.y) * 1e4) as u64, 0usize)));
    seen.insert(key(start.x, start.y, start.heading));
    while let Some(Reverse((_, i))) = open.pop() {
        let (x, y, h) = states[i];
        if d(x, y) < 0.15 {
            return true;
        }
        if states.len() > MAX_STATES {
            return false;
        }
        for k in [-1.0, 0.0, 1.0] {
            let kappa = k / radius_m;
            let at = |s: f64| {
                if kappa == 0.0 {
                    (x + s * h.cos(), y + s * h.sin(), h)
                } else {
                    let h1 = h + kappa * s;
                    (
                        x + (h1.sin() - h.sin()) / kappa,
                        y - (h1.cos() - h.cos()) / kappa,
                        h1,
                    )
                }
            };
            if !(1..=5).all(|j| {
                let (px, py, _) = at(STEP_M * f64::from(j) / 5.0);
                free(Point::new(px, py))
            }) {
                continue;
            }
            let (nx, ny, nh) = at(STEP_M);
            if seen.insert(key(nx, ny, nh)) {
                states.push((nx, ny, nh));
                open.push(Reverse(((d(nx, ny) * 1e4) as u64, states.len() - 1)));
            }
        }
    }
    false
}

fn random_free(grid: &PlanGrid, rng: &mut ChaCha8Rng) -> Point {
    loop {
        let (x, y) = (
            rng.random_range(10..SIDE - 10),
            rng.random_range(10..SIDE - 10),
        );
        if !grid.is_blocked(x, y) {
            return grid.cell_centre(x, y);
        }
    }
}

/// One planning comparison: start/goal pairs at least 8 m apart on the same grid.
struct Trials {
    ours: Vec<f64>,
    theirs: Vec<f64>,
    ours_rebuilt: Vec<f64>,
    theirs_rebuilt: Vec<f64>,
    length_ratio: Vec<f64>,
    expansions: Vec<f64>,
    partial: usize,
    failed: usize,
    /// Full paths found by the planner's dense retry.
    retried: usize,
    /// "No path" where the forward-only reference drives to the goal.
    failed_drivable: usize,
}

fn run_trials(
    occ: &[Occupancy],
    grid: &PlanGrid,
    blocked: &[bool],
    rng: &mut ChaCha8Rng,
    aligned: bool,
) -> Trials {
    let config = PlannerConfig::default();
    let mut t = Trials {
        ours: Vec::new(),
        theirs: Vec::new(),
        ours_rebuilt: Vec::new(),
        theirs_rebuilt: Vec::new(),
        length_ratio: Vec::new(),
        expansions: Vec::new(),
        partial: 0,
        failed: 0,
        retried: 0,
        failed_drivable: 0,
    };
    while t.ours.len() < TRIALS {
        let start = random_free(grid, rng);
        let goal = random_free(grid, rng);
        if start.distance_to(goal) < 8.0 {
            continue;
        }
        let (reference, their_ms) = cpu_ms(|| grid_astar(grid, blocked, start, goal));
        let Some((reference, direction)) = reference else {
            continue;
        };
        let heading = if aligned {
            direction
        } else {
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)
        };
        let request = PlanRequest {
            start: Pose {
                x: start.x,
                y: start.y,
                heading,
            },
            goal,
            budget: Duration::from_millis(200),
        };
        // The planner's budget runs on the same CPU clock.
        let (result, our_ms) = cpu_ms(|| plan(grid, &request, &config, &cpu_now));
        t.ours.push(our_ms);
        t.theirs.push(their_ms);
        let (again, ms) = cpu_ms(|| {
            let bitmap = margin_bitmap(occ, MARGIN);
            grid_astar(grid, &bitmap, start, goal)
        });
        assert_eq!(again.map(|r| r.0), Some(reference));
        t.theirs_rebuilt.push(ms);
        let (again, ms) = cpu_ms(|| {
            let rebuilt = build_grid(occ).expect("the bench grid builds");
            plan(&rebuilt, &request, &config, &cpu_now)
        });
        // Same grid, same answer (unless a budget ran out in one of the two).
        if let (Ok(a), Ok(b)) = (&again, &result) {
            assert!(a.partial || b.partial || a.length_m == b.length_m);
        }
        t.ours_rebuilt.push(ms);
        match result {
            Ok(p) if p.partial => t.partial += 1,
            Ok(p) => {
                t.retried += usize::from(p.dense_retry);
                t.length_ratio.push(p.length_m / reference);
                t.expansions.push(p.expansions as f64);
            }
            Err(_) => {
                t.failed += 1;
                let radius_m = config.min_turn_radius_m * 1.05;
                if drivable_reference(grid, request.start, goal, radius_m) {
                    t.failed_drivable += 1;
                }
            }
        }
    }
    t
}

fn side_by_side(title: &str, ours: Vec<f64>, theirs: Vec<f64>) {
    println!("  {title}");
    let (a50, a99) = summary("    this planner (A* + Hermite)", ours);
    let (b50, b99) = summary("    pathfinding::astar 8-connected", theirs);
    println!(
        "    time ratio ours/pathfinding    p50 {:.2}   p99 {:.2}",
        a50 / b50,
        a99 / b99
    );
}

fn report(title: &str, mut t: Trials) {
    println!("{title}");
    side_by_side(
        "start moved, map unchanged (search only):",
        t.ours,
        t.theirs,
    );
    side_by_side(
        "after a map change (each rebuilds its grid, then searches):",
        t.ours_rebuilt,
        t.theirs_rebuilt,
    );
    t.length_ratio.sort_by(f64::total_cmp);
    t.expansions.sort_by(f64::total_cmp);
    if !t.length_ratio.is_empty() {
        println!(
            "  length ratio ours/grid A*        p50 {:.3}   max {:.3}   min {:.3}",
            pct(&t.length_ratio, 0.5),
            t.length_ratio[t.length_ratio.len() - 1],
            t.length_ratio[0]
        );
        println!(
            "  expansions                       p50 {:.0}   p99 {:.0}",
            pct(&t.expansions, 0.5),
            pct(&t.expansions, 0.99)
        );
    }
    println!(
        "  full paths {} ({} from the dense retry), partial (200 ms budget) {}, no path {}",
        t.length_ratio.len(),
        t.retried,
        t.partial,
        t.failed
    );
    println!(
        "  no path where a forward-only arc search drives to the goal: {}",
        t.failed_drivable
    );
}

fn build_grid(occ: &[Occupancy]) -> Result<PlanGrid, rover_fw::path::PlanGridError> {
    PlanGrid::from_occupancy(SIDE, SIDE, RES, Point::new(0.0, 0.0), occ, MARGIN)
}

fn bench_planning() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let occ = scattered_room(&mut rng);
    let mut grid = None;
    let mut times = Vec::new();
    for _ in 0..50 {
        let (g, ms) = cpu_ms(|| build_grid(&occ));
        grid = Some(g.expect("the bench grid builds"));
        times.push(ms);
    }
    summary("planning grid 400x400 (EDT, margin)", times);
    let grid = grid.expect("built above");
    let mut blocked = Vec::new();
    let mut times = Vec::new();
    for _ in 0..50 {
        let (b, ms) = cpu_ms(|| margin_bitmap(&occ, MARGIN));
        blocked = b;
        times.push(ms);
    }
    summary("margin bitmap 400x400 (disk stamps)", times);
    for y in 0..SIDE {
        for x in 0..SIDE {
            assert_eq!(blocked[y * SIDE + x], grid.is_blocked(x, y), "({x}, {y})");
        }
    }
    println!("  (both block the same cells; load {})", load_average());
    let aligned = run_trials(&occ, &grid, &blocked, &mut rng, true);
    report(
        &format!(
            "re-planning, {TRIALS} start/goal pairs >= 8 m apart, heading along the free way:"
        ),
        aligned,
    );
    let random = run_trials(&occ, &grid, &blocked, &mut rng, false);
    report(
        &format!("the same with {TRIALS} random start headings:"),
        random,
    );
}

fn main() {
    bench_planning();
    println!("load {}", load_average());
}

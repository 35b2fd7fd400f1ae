//! A* over waypoints generated in a window around each node (thesis 6.3, Figures
//! 6.12-6.13, eqs. 6.20-6.21).
//!
//! Expanding a node puts one child on each of `directions` rays, a window out (and
//! with `half_steps` a second one half a window out). When the queue empties with
//! budget left, the search is run once more with twice the rays and half steps on
//! every node within `DENSE_RETRY_WINDOWS` windows of the start: a start close
//! in front of blocked cells has its full-window children blocked and its
//! shortened children too short for the turn they ask, so the default candidates
//! may hold no drivable first segment while a finer set near the start does. When a child is popped its
//! straight line from the parent is traced (the thesis's first test); if the ray
//! meets a blocked cell first, the child is moved in along the ray to just short of
//! it (Figure 6.12's "additional neighbouring cells") and pushed again, if that is
//! still `min_step_cells` out. Then the curve through grandparent, parent and child
//! is checked (Figure 6.13): the segment into the parent has its final shape as soon
//! as the parent's outgoing direction is known, so that segment is checked for free
//! cells and for the minimum turning radius exactly as it will be driven. The first
//! tangent is the rover's heading, so a goal behind the rover needs a drivable turn.
//! Checks run when a node is popped, not when it is pushed: most pushed nodes never
//! come out of the queue.
//!
//! Cost (eqs. 6.20-6.21): `g = D + alpha x (sum of heading changes) / D`. That
//! turning term is not additive, so the queue is ordered by a bound that is: any
//! completion has distance `X >= D + h` (h the distance still to go, at least the
//! straight line: the thesis's admissible heuristic) and turning at least the sum
//! so far, so its cost is at least `min over X >= D + h of X + alpha x turn / X`.
//!
//! Three measures beyond the thesis keep the search short: the heuristic is
//! weighted (`heuristic_weight`; 1 is A* proper), search states are a block of
//! `state_block_cells` cells with the ray index arrived by (hybrid A*), and a search
//! that runs long first switches to a wall-aware distance ([`GoalDistance`]) and
//! later doubles the weight. Every returned path is still checked in full.

use std::collections::{BinaryHeap, HashSet};
use std::f64::consts::TAU;
use std::hash::{BuildHasherDefault, Hasher};

use crate::nav::{Point, Pose};

use super::goal_distance::GoalDistance;
use super::hermite::{HermiteSegment, blended_unit_tangent};
use super::plan_grid::PlanGrid;
use super::schedule::{Route, build};
use super::{Deadline, PlanError, PlannedPath, PlannerConfig};

/// Cosine of the sharpest heading change tried at one node (120 degrees): beyond it
/// no blended curve can keep the radius.
const MIN_TURN_COS: f64 = -0.5;

/// The curve checks use the minimum radius times this, so the waypoints cut from
/// the curve pass the returned-path check too.
const RADIUS_CHECK_FACTOR: f64 = 1.05;

/// Clearance the curve check keeps from blocked cells where it is close to them,
/// metres (at most a quarter cell).
const CURVE_PAD_M: f64 = 0.01;

/// Values of t where a segment's turning radius is checked.
const RADIUS_SAMPLES: usize = 24;

/// A goal this many windows away is tried as a child directly.
const GOAL_REACH_WINDOWS: f64 = 3.0;

/// Nodes tried as the end of a partial path, closest to the goal first.
const PARTIAL_TRIES: usize = 64;

/// Expansions after which the wall-aware heuristic is computed (a search this long
/// is in clutter; shorter ones never pay for it).
const GOAL_DISTANCE_AFTER: usize = 100;

/// Expansions after which the heuristic weight is raised by `ESCALATE_FACTOR`: a
/// search this long is in heavy clutter, and a quick path matters more there than
/// the last few per cent of length.
const ESCALATE_AFTER: usize = 200;

/// Factor on the heuristic weight past `ESCALATE_AFTER` expansions.
const ESCALATE_FACTOR: f64 = 2.5;

/// The clock is read on every this many queue pops (the first one included): a
/// thread CPU clock is a system call, dearer than a pop, and the budget is
/// milliseconds while a pop is about a microsecond.
const DEADLINE_EVERY_POPS: usize = 16;

/// How far from the start, in windows, the retry after an empty queue tries the
/// denser candidates (twice the rays, half steps): the dead ends the retry is for
/// are within the first two segments, and dense candidates everywhere would cost
/// several times the search on the rare long retry.
const DENSE_RETRY_WINDOWS: f64 = 2.0;

/// Nodes the search's tables are first sized for.
const INITIAL_NODES: usize = 2048;

/// Key of the goal node (never closed).
const GOAL_KEY: u64 = u64::MAX;

/// No parent.
const NONE: u32 = u32::MAX;

/// A unit vector.
type Unit = (f64, f64);

fn dist(a: Point, b: Point) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

fn dot(a: Unit, b: Unit) -> f64 {
    a.0 * b.0 + a.1 * b.1
}

/// Unsigned angle between two unit vectors, radians.
fn angle_between(a: Unit, b: Unit) -> f64 {
    (a.0 * b.1 - a.1 * b.0).atan2(dot(a, b)).abs()
}

/// One search node.
#[derive(Debug, Clone, Copy)]
struct Node {
    pos: Point,
    parent: u32,
    /// Direction of the segment from the parent (the heading at the start).
    dir_in: Unit,
    len_in: f64,
    /// Tangent at the parent on this branch.
    tangent_at_parent: Unit,
    dist: f64,
    turn: f64,
    key: u64,
    /// Index into `Search::directions` of the ray from the parent this node lies
    /// on (unused for the goal).
    ray: u16,
    /// Whether the straight line from the parent has been traced.
    line_checked: bool,
}

/// A queue entry: smallest cost bound first, then nearest the goal.
#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Entry {
    rank: std::cmp::Reverse<(u64, u64, u32)>,
}

impl Entry {
    fn new(bound: f64, h: f64, node: u32) -> Self {
        // Non-negative finite floats order as their bits do.
        Self {
            rank: std::cmp::Reverse((bound.to_bits(), h.to_bits(), node)),
        }
    }

    fn node(&self) -> u32 {
        self.rank.0.2
    }
}

/// A multiplicative hash for the packed keys (the default SipHash costs more than
/// the rest of a lookup).
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, v: u64) {
        let x = (v ^ (v >> 31)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.0 = x ^ (x >> 29);
    }
}

type KeySet = HashSet<u64, BuildHasherDefault<KeyHasher>>;

/// Lower bound of eq. 6.20 for any completion (see the module text).
fn cost_bound(distance_to_goal: f64, turn: f64, alpha: f64) -> f64 {
    let k = alpha * turn;
    if k <= 0.0 {
        return distance_to_goal;
    }
    let x = distance_to_goal.max(k.sqrt());
    x + k / x
}

/// The search's inputs and state.
struct Search<'a> {
    grid: &'a PlanGrid,
    start: Pose,
    goal: Point,
    config: &'a PlannerConfig,
    /// Twice `directions` rays: the default candidates use every second one, the
    /// dense ones near the start (on the retry) all of them.
    directions: Vec<Unit>,
    /// Nodes this close to the start get the dense candidates, metres (negative:
    /// none do).
    dense_within_m: f64,
    window_m: f64,
    min_step_m: f64,
    line_step_m: f64,
    curve_step_m: f64,
    curve_pad_m: f64,
    radius_m: f64,
    block_cells: usize,
    weight: f64,
    goal_distance: Option<GoalDistance>,
    nodes: Vec<Node>,
    open: BinaryHeap<Entry>,
    closed: KeySet,
    expanded: Vec<u32>,
}

/// Runs the search; see the module text. When the queue empties with budget
/// left, runs it once more with dense candidates near the start; the expansions
/// reported are those of both runs.
pub(crate) fn search(
    grid: &PlanGrid,
    start: Pose,
    goal: Point,
    config: &PlannerConfig,
    deadline: &Deadline<'_>,
) -> Result<PlannedPath, PlanError> {
    let first = search_once(grid, start, goal, config, deadline, -1.0);
    let Err(PlanError::NoPath { expansions }) = first else {
        return first;
    };
    if deadline.expired() {
        return first;
    }
    let within_m = DENSE_RETRY_WINDOWS * f64::from(config.window_cells) * grid.resolution_m();
    match search_once(grid, start, goal, config, deadline, within_m) {
        Ok(mut path) => {
            path.expansions += expansions;
            path.dense_retry = true;
            Ok(path)
        }
        Err(PlanError::NoPath { expansions: more }) => Err(PlanError::NoPath {
            expansions: expansions + more,
        }),
        Err(e) => Err(e),
    }
}

/// One A* run; nodes within `dense_within_m` of the start get the dense
/// candidates.
fn search_once(
    grid: &PlanGrid,
    start: Pose,
    goal: Point,
    config: &PlannerConfig,
    deadline: &Deadline<'_>,
    dense_within_m: f64,
) -> Result<PlannedPath, PlanError> {
    let r = grid.resolution_m();
    let count = 2 * config.directions;
    let mut s = Search {
        grid,
        start,
        goal,
        config,
        directions: (0..count)
            .map(|k| {
                let (sin, cos) = (f64::from(k) * TAU / f64::from(count)).sin_cos();
                (cos, sin)
            })
            .collect(),
        dense_within_m,
        window_m: f64::from(config.window_cells) * r,
        min_step_m: f64::from(config.min_step_cells) * r,
        line_step_m: r / 2.0,
        curve_step_m: r / 3.0,
        // The returned waypoints are chords of the curve, up to about 6 mm off it
        // on the tightest turn: keep the curve that far from blocked cells.
        curve_pad_m: CURVE_PAD_M.min(0.25 * r),
        radius_m: config.min_turn_radius_m * RADIUS_CHECK_FACTOR,
        block_cells: config.state_block_cells as usize,
        weight: config.heuristic_weight,
        goal_distance: None,
        // Sized for a typical search (tens of expansions, 16 children each), so
        // most plans never regrow or rehash them.
        nodes: Vec::with_capacity(INITIAL_NODES),
        open: BinaryHeap::with_capacity(INITIAL_NODES),
        closed: KeySet::with_capacity_and_hasher(INITIAL_NODES / 8, Default::default()),
        expanded: Vec::with_capacity(INITIAL_NODES / 8),
    };
    let heading = {
        let (sin, cos) = start.heading.sin_cos();
        (cos, sin)
    };
    s.nodes.push(Node {
        pos: start.position(),
        parent: NONE,
        dir_in: heading,
        len_in: f64::INFINITY,
        tangent_at_parent: heading,
        dist: 0.0,
        turn: 0.0,
        key: s.key_of(start.position(), u64::from(count)),
        ray: 0,
        line_checked: true,
    });
    let h0 = dist(start.position(), goal);
    s.open.push(Entry::new(h0, h0, 0));
    let finish = |mut path: PlannedPath, expansions: usize| {
        path.expansions = expansions;
        path.elapsed_ms = deadline.elapsed().as_secs_f64() * 1000.0;
        path
    };

    let mut pops = 0usize;
    while let Some(entry) = s.open.pop() {
        let check_clock = pops.is_multiple_of(DEADLINE_EVERY_POPS);
        pops += 1;
        if (check_clock && deadline.expired()) || s.nodes.len() >= config.max_nodes {
            let path = s.best_partial();
            return Ok(finish(path, s.expanded.len()));
        }
        let n = entry.node();
        let node = s.nodes[n as usize];
        let is_goal = node.key == GOAL_KEY;
        if !is_goal && s.closed.contains(&node.key) {
            continue;
        }
        if !node.line_checked && !s.line_clear_or_shorten(n) {
            continue;
        }
        if !s.parent_segment_clear(n) {
            continue;
        }
        if is_goal {
            if !s.terminal_segment_clear(n) {
                continue;
            }
            if let Some(path) = build(grid, &s.route(n), start, config, false) {
                return Ok(finish(path, s.expanded.len()));
            }
            continue;
        }
        s.closed.insert(node.key);
        s.expanded.push(n);
        if s.expanded.len() == GOAL_DISTANCE_AFTER {
            s.use_goal_distance();
        }
        if s.expanded.len() == ESCALATE_AFTER {
            s.weight *= ESCALATE_FACTOR;
            s.rekey();
        }
        s.expand(n);
    }
    Err(PlanError::NoPath {
        expansions: s.expanded.len(),
    })
}

impl Search<'_> {
    /// Search-state key: the block of cells holding `p` and the direction index
    /// arrived by (hybrid A*: states closer than a block with the same heading are
    /// taken as one).
    fn key_of(&self, p: Point, direction: u64) -> u64 {
        let (x, y) = self.grid.cell_of(p).unwrap_or((0, 0));
        let b = self.block_cells;
        (((x / b) as u64) << 40) | (((y / b) as u64) << 16) | direction
    }

    /// Whether the segment into node `n`'s parent, now that its end tangent is
    /// known, is free and round enough. Trivially true for the start's children.
    fn parent_segment_clear(&self, n: u32) -> bool {
        let node = &self.nodes[n as usize];
        if node.parent == NONE {
            return true;
        }
        let parent = &self.nodes[node.parent as usize];
        if parent.parent == NONE {
            return true;
        }
        let grand = &self.nodes[parent.parent as usize];
        self.curve_clear(&HermiteSegment::from_unit_tangents(
            grand.pos,
            parent.tangent_at_parent,
            parent.pos,
            node.tangent_at_parent,
            self.config.dilatation,
        ))
    }

    /// Whether node `n`'s own segment is free and round enough when the path ends
    /// at `n` (its end tangent is then its own direction).
    fn terminal_segment_clear(&self, n: u32) -> bool {
        let node = &self.nodes[n as usize];
        if node.parent == NONE {
            return true;
        }
        let parent = &self.nodes[node.parent as usize];
        self.curve_clear(&HermiteSegment::from_unit_tangents(
            parent.pos,
            node.tangent_at_parent,
            node.pos,
            node.dir_in,
            self.config.dilatation,
        ))
    }

    /// The second test of thesis 6.3: the turning radius (eq. 6.19) stays above the
    /// minimum and points along the curve are free.
    fn curve_clear(&self, seg: &HermiteSegment) -> bool {
        seg.radius_at_least(self.radius_m, RADIUS_SAMPLES)
            && self.grid.trace_padded(
                |t| seg.point(t),
                seg.speed_bound(),
                self.curve_step_m,
                self.curve_pad_m,
                self.config.unknown_traversable,
            ) >= 1.0
    }

    /// Pushes the children of node `n` (Figure 6.12): one per ray a window out (and
    /// one half a window out with `half_steps`), each straight line traced only when
    /// its child is popped. Within `dense_within_m` of the start: twice the rays and
    /// half steps.
    fn expand(&mut self, n: u32) {
        let node = self.nodes[n as usize];
        let dense = dist(node.pos, self.start.position()) <= self.dense_within_m;
        let stride = if dense { 1 } else { 2 };
        for k in (0..self.directions.len()).step_by(stride) {
            let u = self.directions[k];
            if dot(u, node.dir_in) < MIN_TURN_COS {
                continue;
            }
            let half = 0.5 * self.window_m;
            let steps = [self.window_m, half];
            let count = if (self.config.half_steps || dense) && half >= self.min_step_m {
                2
            } else {
                1
            };
            for &step in &steps[..count] {
                let target = Point::new(node.pos.x + u.0 * step, node.pos.y + u.1 * step);
                // A target outside the window still gets its ray traced: the part
                // of the ray inside may hold a child.
                let target = self.clamp_to_window(target);
                self.push_ray_child(n, target, k, false);
            }
        }
        let to_goal = dist(node.pos, self.goal);
        if to_goal > 1e-9 && to_goal <= self.window_m * GOAL_REACH_WINDOWS {
            self.push_child(n, self.goal, GOAL_KEY, 0, false);
        }
    }

    /// `p` moved inside the planning window if it is outside.
    fn clamp_to_window(&self, p: Point) -> Point {
        let o = self.grid.origin();
        let r = self.grid.resolution_m();
        let (w, h) = (self.grid.width() as f64 * r, self.grid.height() as f64 * r);
        Point::new(
            p.x.clamp(o.x, o.x + w - 1e-9),
            p.y.clamp(o.y, o.y + h - 1e-9),
        )
    }

    /// Pushes the child at the centre of the cell holding `target` on ray `k` of
    /// node `n`, unless it is the node's own cell.
    fn push_ray_child(&mut self, n: u32, target: Point, k: usize, line_checked: bool) {
        let Some((cx, cy)) = self.grid.cell_of(target) else {
            return;
        };
        let child = self.grid.cell_centre(cx, cy);
        if dist(child, self.nodes[n as usize].pos) > 0.5 * self.grid.resolution_m() {
            let key = self.key_of(child, k as u64);
            self.push_child(n, child, key, k as u16, line_checked);
        }
    }

    /// The thesis's first test, for a popped node: is the straight line from its
    /// parent free? When not, the child is moved in along its ray to just short of
    /// the first blocked point (Figure 6.12's neighbouring cells) and pushed again if
    /// that is still `min_step_cells` out and its own line is free.
    fn line_clear_or_shorten(&mut self, n: u32) -> bool {
        let node = self.nodes[n as usize];
        let parent = self.nodes[node.parent as usize];
        let unknown_ok = self.config.unknown_traversable;
        let free = self
            .grid
            .line_free_fraction(parent.pos, node.pos, self.line_step_m, unknown_ok);
        if free >= 1.0 {
            return true;
        }
        if node.key == GOAL_KEY {
            return false;
        }
        let u = self.directions[usize::from(node.ray)];
        let reach = free * node.len_in - 0.5 * self.grid.resolution_m();
        if reach >= self.min_step_m - 1e-9 {
            let target = Point::new(parent.pos.x + u.0 * reach, parent.pos.y + u.1 * reach);
            if let Some((cx, cy)) = self.grid.cell_of(target) {
                let child = self.grid.cell_centre(cx, cy);
                if self
                    .grid
                    .line_passable(parent.pos, child, self.line_step_m, unknown_ok)
                {
                    self.push_ray_child(node.parent, child, usize::from(node.ray), true);
                }
            }
        }
        false
    }

    /// Adds a child of node `n` at `pos` to the queue unless its state is closed or
    /// its tangent cannot be formed.
    fn push_child(&mut self, n: u32, pos: Point, key: u64, ray: u16, line_checked: bool) {
        if key != GOAL_KEY && self.closed.contains(&key) {
            return;
        }
        let node = self.nodes[n as usize];
        let len = dist(node.pos, pos);
        let dir = ((pos.x - node.pos.x) / len, (pos.y - node.pos.y) / len);
        if dot(dir, node.dir_in) < MIN_TURN_COS {
            return;
        }
        let tangent_at_parent = if node.parent == NONE {
            node.dir_in
        } else {
            match blended_unit_tangent(node.dir_in, node.len_in, dir, len) {
                Some(t) => t,
                None => return,
            }
        };
        let child = Node {
            pos,
            parent: n,
            dir_in: dir,
            len_in: len,
            tangent_at_parent,
            dist: node.dist + len,
            turn: node.turn + angle_between(node.dir_in, dir),
            key,
            ray,
            line_checked,
        };
        let id = self.nodes.len() as u32;
        self.nodes.push(child);
        if let Some(entry) = self.entry(id) {
            self.open.push(entry);
        }
    }

    /// Remaining-distance estimate from `p`: the straight line (thesis 6.3.5), or
    /// the wall-aware bound once computed when that is larger.
    fn heuristic(&self, p: Point) -> f64 {
        let straight = dist(p, self.goal);
        match &self.goal_distance {
            Some(field) => straight.max(field.lower_bound(p)),
            None => straight,
        }
    }

    /// The queue entry of node `id`, `None` when the goal cannot be reached from it.
    fn entry(&self, id: u32) -> Option<Entry> {
        let node = &self.nodes[id as usize];
        let h = self.heuristic(node.pos);
        if h.is_infinite() {
            return None;
        }
        let bound = cost_bound(node.dist + self.weight * h, node.turn, self.config.alpha);
        Some(Entry::new(bound, h, id))
    }

    /// Computes the wall-aware heuristic and re-orders the queue by it.
    fn use_goal_distance(&mut self) {
        self.goal_distance = Some(GoalDistance::new(
            self.grid,
            self.goal,
            self.config.unknown_traversable,
        ));
        self.rekey();
    }

    /// Rebuilds the queue after the heuristic or its weight changed.
    fn rekey(&mut self) {
        let waiting = std::mem::take(&mut self.open).into_vec();
        self.open = waiting
            .iter()
            .filter_map(|e| self.entry(e.node()))
            .collect();
    }

    /// The waypoints from the start to node `n` and the tangent at each.
    fn route(&self, n: u32) -> Route {
        let mut chain = vec![n];
        let mut at = n;
        while self.nodes[at as usize].parent != NONE {
            at = self.nodes[at as usize].parent;
            chain.push(at);
        }
        chain.reverse();
        let angle = |u: Unit| u.1.atan2(u.0);
        let points = chain.iter().map(|&i| self.nodes[i as usize].pos).collect();
        let mut tangents: Vec<f64> = chain
            .windows(2)
            .map(|w| angle(self.nodes[w[1] as usize].tangent_at_parent))
            .collect();
        tangents.push(angle(self.nodes[n as usize].dir_in));
        Route { points, tangents }
    }

    /// The expanded node nearest the goal whose path can end there, as a partial
    /// path (the start alone, with no waypoints, when none can).
    fn best_partial(&self) -> PlannedPath {
        let mut order: Vec<u32> = self.expanded.clone();
        let h = |n: u32| dist(self.nodes[n as usize].pos, self.goal);
        order.sort_by(|&a, &b| h(a).total_cmp(&h(b)));
        for &n in order.iter().take(PARTIAL_TRIES) {
            if n == 0 || !self.terminal_segment_clear(n) {
                continue;
            }
            if let Some(path) = build(self.grid, &self.route(n), self.start, self.config, true) {
                return path;
            }
        }
        PlannedPath {
            waypoints: Vec::new(),
            length_m: 0.0,
            partial: true,
            closest_approach_m: self.grid.clearance_at(self.start.position()),
            elapsed_ms: 0.0,
            min_turn_radius_m: None,
            expansions: 0,
            dense_retry: false,
        }
    }
}

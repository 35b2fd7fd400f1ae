//! Path planning on the map (thesis chapter 6, section 6.3).
//!
//! [`plan`] runs A* ([`search`]) from the rover's pose to a goal over waypoints
//! generated in a window around each expanded node (Figure 6.12). A child is kept
//! when the straight line to it is free and then when the cubic curve through the
//! waypoints ([`hermite`], eq. 6.16) is free and never turns tighter than the
//! rover's minimum radius. The cost is distance plus a turning term (eqs.
//! 6.20-6.21). The result is resampled into waypoints about 15 cm apart with a
//! speed schedule ([`schedule`]). The grid searched is a dense window of the map
//! with the safety margin applied ([`plan_grid`]).
//!
//! Beyond the thesis: the start heading is the first tangent (a goal behind the
//! rover gives a turn it can drive, not a kink); no path with a turn under the
//! minimum radius is returned; and when the time budget runs out the best partial
//! path is returned, marked partial; and when the search runs out of candidates
//! with budget left it is retried once with denser ones near the start. Time comes from an injected clock, so a test
//! decides when the budget ends.

pub mod goal_distance;
pub mod hermite;
pub mod plan_grid;
pub mod schedule;
pub mod search;

#[cfg(test)]
mod tests;

use std::fmt;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::nav::{Point, Pose};

pub use plan_grid::{CellClass, Occupancy, PlanGrid, PlanGridError};

/// Planner settings a lab tunes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct PlannerConfig {
    /// Radius of the search window around an expanded node, cells (Figure 6.12).
    pub window_cells: u32,
    /// Directions tried from each node.
    pub directions: u32,
    /// Shortest step tried when a direction's full step is blocked, cells.
    pub min_step_cells: u32,
    /// Also try a child half a window out on every ray: tighter turns and narrower
    /// gaps, at several times the search time.
    pub half_steps: bool,
    /// Weight of the turning cost, alpha of eq. 6.20 (metres squared per radian).
    pub alpha: f64,
    /// Factor on the (admissible, straight-line) heuristic when ordering the
    /// queue: 1 is A* proper, which returns the cheapest path of its search graph;
    /// above 1 is weighted A*, which expands far fewer nodes and returns a path
    /// costing at most this factor more (in practice about 1 % longer).
    pub heuristic_weight: f64,
    /// Search states closer than this many cells, arriving the same way, count as
    /// one (hybrid A*).
    pub state_block_cells: u32,
    /// Smallest turning radius the rover can drive, metres (spec: 0.45).
    pub min_turn_radius_m: f64,
    /// Tangent length per metre of segment, the coefficient of dilatation (eq. 6.16).
    pub dilatation: f64,
    /// Whether paths may cross unknown cells (the rover stops before them).
    pub unknown_traversable: bool,
    /// Spacing of the returned waypoints along the curve, metres.
    pub waypoint_spacing_m: f64,
    /// Speed on free cells, m/s.
    pub cruise_speed_mps: f64,
    /// Speed where the path passes near an obstacle, m/s.
    pub slow_speed_mps: f64,
    /// Closer to an obstacle than this (cell centre to cell centre) is "near", metres.
    pub slow_clearance_m: f64,
    /// Most search nodes one plan may create (memory bound).
    pub max_nodes: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            window_cells: 12,
            directions: 16,
            min_step_cells: 2,
            half_steps: false,
            alpha: 0.5,
            heuristic_weight: 1.2,
            state_block_cells: 3,
            min_turn_radius_m: 0.45,
            dilatation: 1.0,
            unknown_traversable: true,
            waypoint_spacing_m: 0.15,
            cruise_speed_mps: 0.08,
            slow_speed_mps: 0.04,
            slow_clearance_m: 0.35,
            // About 90 bytes a node: 18 MB at most.
            max_nodes: 200_000,
        }
    }
}

impl PlannerConfig {
    /// Checks every value against its range (one row per key).
    pub fn validate(&self) -> Result<(), PlanError> {
        let pos = |v: f64, hi: f64| v.is_finite() && v > 0.0 && v <= hi;
        let rows: [(&'static str, bool, &'static str); 15] = [
            (
                "window_cells",
                (2..=200).contains(&self.window_cells),
                "2..=200",
            ),
            ("directions", (4..=64).contains(&self.directions), "4..=64"),
            (
                "min_step_cells",
                self.min_step_cells >= 1 && self.min_step_cells <= self.window_cells,
                "1..=window_cells",
            ),
            ("half_steps", true, "true or false"),
            (
                "alpha",
                self.alpha.is_finite() && (0.0..=100.0).contains(&self.alpha),
                "0..=100",
            ),
            (
                "heuristic_weight",
                (1.0..=3.0).contains(&self.heuristic_weight),
                "1..=3",
            ),
            (
                "state_block_cells",
                self.state_block_cells >= 1 && self.state_block_cells <= self.window_cells,
                "1..=window_cells",
            ),
            (
                "min_turn_radius_m",
                pos(self.min_turn_radius_m, 10.0),
                "in (0, 10]",
            ),
            ("dilatation", pos(self.dilatation, 4.0), "in (0, 4]"),
            ("unknown_traversable", true, "true or false"),
            (
                "waypoint_spacing_m",
                pos(self.waypoint_spacing_m, 2.0),
                "in (0, 2]",
            ),
            (
                "cruise_speed_mps",
                pos(self.cruise_speed_mps, 2.0),
                "in (0, 2]",
            ),
            (
                "slow_speed_mps",
                pos(self.slow_speed_mps, 2.0) && self.slow_speed_mps <= self.cruise_speed_mps,
                "in (0, cruise_speed_mps]",
            ),
            (
                "slow_clearance_m",
                self.slow_clearance_m.is_finite() && (0.0..=10.0).contains(&self.slow_clearance_m),
                "0..=10",
            ),
            (
                "max_nodes",
                (1..=50_000_000).contains(&self.max_nodes),
                "1..=50000000",
            ),
        ];
        match rows.into_iter().find(|(_, ok, _)| !ok) {
            Some((key, _, range)) => Err(PlanError::Config { key, range }),
            None => Ok(()),
        }
    }
}

/// One planning question.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRequest {
    /// Where the rover is and which way it faces.
    pub start: Pose,
    /// Where it should go.
    pub goal: Point,
    /// How long the search may take; then the best partial path is returned.
    pub budget: Duration,
}

/// One point of the returned path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Waypoint {
    /// Map frame x, metres.
    pub x: f64,
    /// Map frame y, metres.
    pub y: f64,
    /// Speed to drive towards this waypoint, m/s: cruise on free cells, slower near
    /// obstacles, 0 from the first unknown cell on (stop before it and look).
    pub speed_mps: f64,
}

/// A planned path.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannedPath {
    /// Waypoints along the curve, about `waypoint_spacing_m` apart, the last one at
    /// the goal (or where a partial path ends); the start is not repeated.
    pub waypoints: Vec<Waypoint>,
    /// Length along the curve, metres.
    pub length_m: f64,
    /// True when the budget ran out first and this path ends short of the goal.
    pub partial: bool,
    /// Least distance from the curve to an obstacle cell, metres (cell centre to
    /// cell centre); `None` when the grid has no obstacle.
    pub closest_approach_m: Option<f64>,
    /// Search time by the injected clock, milliseconds.
    pub elapsed_ms: f64,
    /// Tightest turn along the curve, metres (eq. 6.19); `None` when straight.
    pub min_turn_radius_m: Option<f64>,
    /// Nodes the search expanded (both runs when it was retried).
    pub expansions: usize,
    /// True when the first search ran out of candidates and this path came from
    /// the retry with denser candidates near the start.
    pub dense_retry: bool,
}

/// Why no path came back.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PlanError {
    /// A planner setting is outside its range.
    Config {
        /// The setting.
        key: &'static str,
        /// Its range.
        range: &'static str,
    },
    /// The start is outside the grid or not finite.
    StartOutside,
    /// The goal is outside the grid or not finite.
    GoalOutside,
    /// The start is on an obstacle or within its margin.
    StartBlocked,
    /// The goal is on an obstacle, within its margin, or unknown while unknown
    /// cells are not traversable.
    GoalBlocked,
    /// Every reachable node was expanded without reaching the goal.
    NoPath {
        /// Nodes expanded.
        expansions: usize,
    },
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config { key, range } => write!(f, "planner setting {key} must be {range}"),
            Self::StartOutside => write!(f, "the start is outside the planning window"),
            Self::GoalOutside => write!(f, "the goal is outside the planning window"),
            Self::StartBlocked => write!(
                f,
                "the start is on an obstacle or inside its safety margin: back away first"
            ),
            Self::GoalBlocked => {
                write!(f, "the goal is on an obstacle or inside its safety margin")
            }
            Self::NoPath { expansions } => write!(
                f,
                "no path to the goal: every reachable waypoint ({expansions}) was tried"
            ),
        }
    }
}

impl core::error::Error for PlanError {}

/// The time budget of one search, read from an injected clock.
pub struct Deadline<'a> {
    now: &'a dyn Fn() -> Duration,
    start: Duration,
    budget: Duration,
}

impl<'a> Deadline<'a> {
    /// A budget starting at `now()`.
    pub fn new(now: &'a dyn Fn() -> Duration, budget: Duration) -> Self {
        Self {
            now,
            start: now(),
            budget,
        }
    }

    /// Time used so far.
    pub fn elapsed(&self) -> Duration {
        (self.now)().saturating_sub(self.start)
    }

    /// Whether the budget is used up.
    pub fn expired(&self) -> bool {
        self.elapsed() >= self.budget
    }
}

/// A monotonic clock for [`plan`] outside tests: time since this call.
pub fn monotonic_clock() -> impl Fn() -> Duration {
    let start = Instant::now();
    move || start.elapsed()
}

/// Plans from `request.start` to `request.goal` on `grid` (thesis 6.3), reading
/// time from `now` against `request.budget`.
pub fn plan(
    grid: &PlanGrid,
    request: &PlanRequest,
    config: &PlannerConfig,
    now: &dyn Fn() -> Duration,
) -> Result<PlannedPath, PlanError> {
    config.validate()?;
    let deadline = Deadline::new(now, request.budget);
    let start = request.start;
    if !start.heading.is_finite() {
        return Err(PlanError::StartOutside);
    }
    match grid.class_at(start.position()) {
        None => return Err(PlanError::StartOutside),
        Some(CellClass::Obstacle | CellClass::Margin) => return Err(PlanError::StartBlocked),
        Some(_) => {}
    }
    match grid.class_at(request.goal) {
        None => return Err(PlanError::GoalOutside),
        Some(CellClass::Free) => {}
        Some(CellClass::Unknown) if config.unknown_traversable => {}
        Some(_) => return Err(PlanError::GoalBlocked),
    }
    let to_goal = start.position().distance_to(request.goal);
    if to_goal < 0.5 * grid.resolution_m() {
        // Already there: nothing to drive.
        return Ok(PlannedPath {
            waypoints: Vec::new(),
            length_m: 0.0,
            partial: false,
            closest_approach_m: grid.clearance_at(start.position()),
            elapsed_ms: deadline.elapsed().as_secs_f64() * 1000.0,
            min_turn_radius_m: None,
            expansions: 0,
            dense_retry: false,
        });
    }
    search::search(grid, start, request.goal, config, &deadline)
}

//! One navigation cycle as a step function (thesis 6, Figure 6.1): both cameras'
//! cell probabilities onto the map from the believed pose, the current path
//! checked against the map, a re-plan when it is blocked, exhausted or missing.
//!
//! [`Navigator::step`] takes the time, the pose and the eyes as arguments and
//! returns what to publish, so a test drives it with fake eyes and no clock.

use std::time::Duration;

use crate::nav::goal::{Plan, Waypoint as GoalWaypoint};
use crate::nav::{Point, Pose};
use crate::path::{self, CellClass, PlanGrid, PlanRequest, PlannedPath, PlannerConfig};
use crate::perception::mapping::{adjust_consecutive, integrate_view};
use crate::perception::{
    CellProbabilities, GridMap, MapConfig, MapError, MappingConfig, PanTilt, StereoRig,
};

/// Cells below the threshold a run of obstacle cells may skip and go on, in the
/// consecutive-cell adjustment of thesis 6.2.3 as navigation applies it
/// ([`adjust_consecutive`]): the detector's recall is far from 1 on an obstacle's
/// side, and each miss would otherwise start a new run at full strength, an
/// obstacle on the ground far behind the real one.
pub(crate) const RUN_BRIDGE_CELLS: usize = 2;

/// One camera's frame as the navigator maps it: the cells' obstacle probabilities
/// and the believed pose the frame was taken from.
#[derive(Debug, Clone)]
pub struct Sighting {
    /// The believed pose when the frame was asked for.
    pub pose: Pose,
    /// Obstacle probability per cell.
    pub cells: CellProbabilities,
}

/// What a navigation cycle sees: both cameras' obstacle probabilities per cell.
pub trait Eyes {
    /// Looks now: `[left, right]`, each with the pose `pose_now` gave when its frame
    /// was taken, `None` for a frame taken while the rover moved too far to place it
    /// (see [`CameraEyes`](super::CameraEyes)); or why the cameras gave nothing.
    fn look(&mut self, pose_now: &dyn Fn() -> Pose) -> Result<[Option<Sighting>; 2], String>;
}

/// Settings of the navigator (from `[navigation]`, `[nav.goal]` and the rig).
#[derive(Debug, Clone)]
pub struct NavigatorSettings {
    /// The map (cell size, margin, low-pass trust).
    pub map: MapConfig,
    /// How frames go on the map.
    pub mapping: MappingConfig,
    /// The planner (speeds, turning radius, waypoint spacing).
    pub planner: PlannerConfig,
    /// The stereo pair's geometry.
    pub rig: StereoRig,
    /// The pan-tilt unit's angles while navigating (what the rover commanded).
    pub pan_tilt: PanTilt,
    /// Time one plan may take.
    pub plan_budget: Duration,
    /// Speed over cells not yet seen, m/s (the planner itself says 0 there).
    pub unknown_speed_mps: f64,
    /// The goal is reached within this distance, metres.
    pub arrival_tolerance_m: f64,
    /// The planning window's margin around the rover and the goal, metres.
    pub detour_m: f64,
    /// Cycles in a row with no usable path before the goal is given up.
    pub give_up_cycles: u32,
}

/// Why a goal was given up.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum NavFailure {
    /// The planner found no way for `cycles` cycles in a row.
    NoPath {
        /// The planner's last answer.
        reason: String,
        /// Cycles in a row.
        cycles: u32,
    },
    /// The cameras gave nothing for `cycles` cycles in a row.
    Blind {
        /// The last camera error.
        reason: String,
        /// Cycles in a row.
        cycles: u32,
    },
    /// The map refused an update.
    Map(MapError),
}

impl std::fmt::Display for NavFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoPath { reason, cycles } => {
                write!(f, "no path to the goal for {cycles} cycles: {reason}")
            }
            Self::Blind { reason, cycles } => {
                write!(f, "the cameras gave no frame for {cycles} cycles: {reason}")
            }
            Self::Map(err) => write!(f, "the obstacle map refused an update: {err}"),
        }
    }
}

impl core::error::Error for NavFailure {}

/// Where the navigator is with its goal.
#[derive(Debug, Clone, PartialEq)]
pub enum NavPhase {
    /// No goal.
    Idle,
    /// Driving a path to the goal.
    Driving,
    /// Waiting for a usable path (the wheels held).
    Waiting,
    /// Within the arrival tolerance of the goal.
    Arrived,
    /// Given up.
    Failed(NavFailure),
}

/// Why a plan was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanReason {
    /// There was no path yet.
    NoPath,
    /// A waypoint ahead now lies on an obstacle or its margin.
    Blocked,
    /// The path (a partial one) ended short of the goal.
    Exhausted,
}

/// What one cycle did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// The phase after the cycle.
    pub phase: NavPhase,
    /// A plan to publish to goal management (an empty plan holds the wheels).
    pub publish: Option<Plan>,
    /// Why a plan was made this cycle.
    pub planned: Option<PlanReason>,
    /// Time spent detecting and mapping, by `now()`.
    pub perceive: Duration,
    /// Time spent planning, by `now()`.
    pub plan: Duration,
}

/// The navigation loop's state: the map, the goal, the path and its counters.
pub struct Navigator {
    settings: NavigatorSettings,
    map: GridMap,
    goal: Option<Point>,
    path: Vec<path::Waypoint>,
    /// Index of the next path waypoint ahead of the rover.
    next: usize,
    phase: NavPhase,
    plans: u32,
    replans: u32,
    no_path_cycles: u32,
    blind_cycles: u32,
    /// Frames not mapped because the rover moved too far while they were taken.
    frames_dropped: u64,
    closest_m: Option<f64>,
}

impl Navigator {
    /// A navigator with an empty (all unknown) map.
    pub fn new(settings: NavigatorSettings) -> Result<Self, MapError> {
        let map = GridMap::new(settings.map)?;
        Ok(Self {
            settings,
            map,
            goal: None,
            path: Vec::new(),
            next: 0,
            phase: NavPhase::Idle,
            plans: 0,
            replans: 0,
            no_path_cycles: 0,
            blind_cycles: 0,
            frames_dropped: 0,
            closest_m: None,
        })
    }

    /// Drives to `goal` (start frame) from the next cycle on; the map is kept.
    pub fn set_goal(&mut self, goal: Point) {
        self.goal = Some(goal);
        self.path.clear();
        self.next = 0;
        self.no_path_cycles = 0;
        self.blind_cycles = 0;
        self.phase = NavPhase::Driving;
    }

    /// Forgets the goal: the next cycles do nothing.
    pub fn stop(&mut self) {
        self.goal = None;
        self.path.clear();
        self.phase = NavPhase::Idle;
    }

    /// The phase after the last cycle.
    pub fn phase(&self) -> &NavPhase {
        &self.phase
    }

    /// The obstacle map.
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// The path being driven.
    pub fn path(&self) -> &[path::Waypoint] {
        &self.path
    }

    /// Plans made since start.
    pub fn plans(&self) -> u32 {
        self.plans
    }

    /// Plans made while a path was already being driven (blocked or exhausted).
    pub fn replans(&self) -> u32 {
        self.replans
    }

    /// Frames left off the map because the rover moved too far while they were
    /// taken.
    pub fn frames_dropped(&self) -> u64 {
        self.frames_dropped
    }

    /// Least distance from the believed pose to an obstacle on the map seen so
    /// far, metres (cell centre to cell centre).
    pub fn closest_approach_m(&self) -> Option<f64> {
        self.closest_m
    }

    /// One cycle at `pose` (start frame): look, map, check, maybe re-plan. `now`
    /// times the parts and bounds the planner.
    pub fn step(
        &mut self,
        pose_now: &dyn Fn() -> Pose,
        eyes: &mut dyn Eyes,
        now: &dyn Fn() -> Duration,
    ) -> StepReport {
        let t0 = now();
        let mut report = StepReport {
            phase: self.phase.clone(),
            publish: None,
            planned: None,
            perceive: Duration::ZERO,
            plan: Duration::ZERO,
        };
        let Some(goal) = self.goal else {
            return report;
        };
        if matches!(self.phase, NavPhase::Arrived | NavPhase::Failed(_)) {
            return report;
        }
        if let Err(failure) = self.perceive(pose_now, eyes) {
            return self.give_up(report, failure);
        }
        // The pose after the frames: the path starts where the rover is now.
        let pose = pose_now();
        let t1 = now();
        report.perceive = t1.saturating_sub(t0);
        let grid = match PlanGrid::around(&self.map, pose.position(), goal, self.settings.detour_m)
        {
            Ok(grid) => grid,
            Err(err) => return self.no_path(report, err.to_string()),
        };
        self.note_clearance(&grid, pose);
        if pose.position().distance_to(goal) <= self.settings.arrival_tolerance_m {
            self.phase = NavPhase::Arrived;
            report.phase = NavPhase::Arrived;
            return report;
        }
        self.advance(pose);
        let Some(reason) = self.plan_reason(&grid, goal) else {
            report.publish = self.respeed(&grid);
            report.phase = self.phase.clone();
            return report;
        };
        report = self.replan(report, &grid, pose, goal, reason, now);
        report.plan = now().saturating_sub(t1);
        report
    }

    /// Both cameras onto the map; a few blind cycles in a row are ridden out (the
    /// map keeps what it knew), more give the goal up.
    fn perceive(
        &mut self,
        pose_now: &dyn Fn() -> Pose,
        eyes: &mut dyn Eyes,
    ) -> Result<(), NavFailure> {
        match eyes.look(pose_now) {
            Ok(frames) => {
                self.blind_cycles = 0;
                for (side, sighting) in frames.into_iter().enumerate() {
                    let Some(Sighting { pose, mut cells }) = sighting else {
                        self.frames_dropped += 1;
                        continue;
                    };
                    let view = &self.settings.rig.views(pose, self.settings.pan_tilt)[side];
                    adjust_consecutive(
                        &mut cells,
                        &self.settings.mapping.adjustment,
                        RUN_BRIDGE_CELLS,
                    );
                    integrate_view(
                        &mut self.map,
                        view,
                        &cells,
                        self.settings.mapping.max_range_m,
                    )
                    .map_err(NavFailure::Map)?;
                }
                Ok(())
            }
            Err(reason) => {
                self.blind_cycles += 1;
                if self.blind_cycles >= self.settings.give_up_cycles {
                    Err(NavFailure::Blind {
                        reason,
                        cycles: self.blind_cycles,
                    })
                } else {
                    tracing::warn!(%reason, "navigation: no frame this cycle");
                    Ok(())
                }
            }
        }
    }

    fn note_clearance(&mut self, grid: &PlanGrid, pose: Pose) {
        if let Some(d) = grid.clearance_at(pose.position()) {
            self.closest_m = Some(self.closest_m.map_or(d, |c| c.min(d)));
        }
    }

    /// Moves `next` past the waypoints the rover has reached or passed: the
    /// nearest waypoint among the next few, then one on if the rover is beyond it.
    fn advance(&mut self, pose: Pose) {
        let p = pose.position();
        let ahead = self.path.len().min(self.next + 8);
        if let Some((i, _)) =
            (self.next..ahead)
                .map(|i| (i, self.path[i]))
                .min_by(|(_, a), (_, b)| {
                    let da = p.distance_to(Point::new(a.x, a.y));
                    let db = p.distance_to(Point::new(b.x, b.y));
                    da.total_cmp(&db)
                })
        {
            let w = self.path[i];
            let (along, _) = pose.to_local(Point::new(w.x, w.y));
            self.next = if along < 0.0 { i + 1 } else { i };
        }
    }

    /// Whether the path needs planning again, and why.
    fn plan_reason(&self, grid: &PlanGrid, goal: Point) -> Option<PlanReason> {
        if self.path.is_empty() {
            return Some(PlanReason::NoPath);
        }
        let ahead = &self.path[self.next.min(self.path.len())..];
        let step = 0.5 * grid.resolution_m();
        let blocked = ahead.windows(2).any(|w| {
            let (a, b) = (Point::new(w[0].x, w[0].y), Point::new(w[1].x, w[1].y));
            !grid.line_passable(a, b, step, true)
        }) || ahead.iter().any(|w| {
            matches!(
                grid.class_at(Point::new(w.x, w.y)),
                Some(CellClass::Obstacle | CellClass::Margin) | None
            )
        });
        if blocked {
            return Some(PlanReason::Blocked);
        }
        let end = self.path[self.path.len() - 1];
        let short = Point::new(end.x, end.y).distance_to(goal) > self.settings.arrival_tolerance_m;
        // A partial path is extended once the rover is within two waypoints of its end.
        (short && self.path.len().saturating_sub(self.next) <= 2).then_some(PlanReason::Exhausted)
    }

    fn replan(
        &mut self,
        mut report: StepReport,
        grid: &PlanGrid,
        pose: Pose,
        goal: Point,
        reason: PlanReason,
        now: &dyn Fn() -> Duration,
    ) -> StepReport {
        let request = PlanRequest {
            start: pose,
            goal,
            budget: self.settings.plan_budget,
        };
        let planned = path::plan(grid, &request, &self.settings.planner, now);
        match planned {
            Ok(planned) if self.makes_progress(&planned, pose, goal) => {
                if !self.path.is_empty() {
                    self.replans += 1;
                }
                self.plans += 1;
                self.no_path_cycles = 0;
                tracing::info!(
                    ?reason,
                    waypoints = planned.waypoints.len(),
                    partial = planned.partial,
                    elapsed_ms = planned.elapsed_ms,
                    "navigation: planned"
                );
                tracing::debug!(
                    path = ?planned.waypoints.iter().map(|w| (w.x, w.y)).collect::<Vec<_>>(),
                    "navigation: the new path"
                );
                report.planned = Some(reason);
                self.path = planned.waypoints;
                self.next = 0;
                self.respeed(grid);
                report.publish = Some(self.remaining_plan());
                self.phase = NavPhase::Driving;
                report.phase = NavPhase::Driving;
                report
            }
            Ok(_) => self.no_path(report, "the best path found gets no nearer the goal".into()),
            Err(err) => self.no_path(report, err.to_string()),
        }
    }

    /// A partial path must end nearer the goal than the rover is, or driving it
    /// gets nowhere.
    fn makes_progress(&self, planned: &PlannedPath, pose: Pose, goal: Point) -> bool {
        let Some(end) = planned.waypoints.last() else {
            return false;
        };
        let end = Point::new(end.x, end.y);
        !planned.partial
            || end.distance_to(goal) + self.settings.map.resolution_m
                < pose.position().distance_to(goal)
    }

    /// No usable path this cycle: hold the wheels, and give up after a few.
    fn no_path(&mut self, mut report: StepReport, reason: String) -> StepReport {
        self.no_path_cycles += 1;
        self.path.clear();
        self.next = 0;
        report.publish = Some(Plan::default());
        if self.no_path_cycles >= self.settings.give_up_cycles {
            let failure = NavFailure::NoPath {
                reason,
                cycles: self.no_path_cycles,
            };
            return self.give_up(report, failure);
        }
        tracing::warn!(%reason, cycles = self.no_path_cycles, "navigation: no path, holding");
        self.phase = NavPhase::Waiting;
        report.phase = NavPhase::Waiting;
        report
    }

    fn give_up(&mut self, mut report: StepReport, failure: NavFailure) -> StepReport {
        tracing::warn!(%failure, "navigation: goal given up");
        self.path.clear();
        self.phase = NavPhase::Failed(failure);
        report.phase = self.phase.clone();
        report.publish = Some(Plan::default());
        report
    }

    /// The speed of each waypoint ahead from what the map knows now: unknown
    /// cells at the unknown speed (the planner itself says 0 from the first one
    /// on: stop and look; here the rover drives on slowly and re-plans as the
    /// cells become known, see the module index), near an obstacle slow, else
    /// cruise. When a speed changed, the rest of the path goes out again.
    fn respeed(&mut self, grid: &PlanGrid) -> Option<Plan> {
        let planner = &self.settings.planner;
        let mut changed = false;
        let from = self.next.min(self.path.len());
        for w in &mut self.path[from..] {
            let p = Point::new(w.x, w.y);
            let speed = match grid.class_at(p) {
                Some(CellClass::Unknown) => self.settings.unknown_speed_mps,
                _ if grid
                    .clearance_at(p)
                    .is_some_and(|d| d < planner.slow_clearance_m) =>
                {
                    planner.slow_speed_mps
                }
                _ => planner.cruise_speed_mps,
            };
            changed |= (speed - w.speed_mps).abs() > 1e-9;
            w.speed_mps = speed;
        }
        changed.then(|| self.remaining_plan())
    }

    /// The path from the next waypoint on as goal management's plan, the last
    /// waypoint required.
    fn remaining_plan(&self) -> Plan {
        let ahead = &self.path[self.next.min(self.path.len())..];
        let n = ahead.len();
        let waypoints = ahead
            .iter()
            .enumerate()
            .map(|(i, w)| GoalWaypoint {
                point: Point::new(w.x, w.y),
                speed_mps: w.speed_mps,
                required: i + 1 == n,
            })
            .collect();
        Plan { waypoints }
    }
}

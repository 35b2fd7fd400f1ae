//! The small, explicit state the navigation loops share (thesis table 6.1) and the
//! loops' timing statistics, behind one handle with the failsafe
//! ([`super::failsafe`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use serde::Serialize;

pub use super::failsafe::{Failsafe, FailsafeReason, StopRecord};
use crate::nav::ackermann::{Curvature, WHEEL_COUNT};
use crate::nav::goal::{GoalMode, Plan, Waypoint};
use crate::nav::pose::Pose;

/// Timing of one loop, as measured by the loop itself.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LoopStats {
    /// Loop name.
    pub name: &'static str,
    /// Target rate, Hz.
    pub target_hz: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that started later than one period after the previous one, or
    /// whose work took longer than a period. Nothing is skipped: the late cycle
    /// runs with the real, longer dt.
    pub overruns: u64,
    /// Last measured period, seconds.
    pub last_period_s: f64,
    /// Longest measured period, seconds.
    pub max_period_s: f64,
    /// Mean measured period, seconds.
    pub mean_period_s: f64,
    /// Longest time spent in one cycle's work (wall clock), seconds.
    pub max_work_s: f64,
    /// Total time spent in the work (wall clock), seconds.
    pub total_work_s: f64,
    /// Hardware reads or writes that failed.
    pub hardware_errors: u64,
}

/// The state shared between the loops (thesis table 6.1, plus what the loops
/// need to cooperate: the commanded turn for dead reckoning, the odometer for the
/// speed controller).
#[derive(Debug, Clone, PartialEq)]
pub struct NavState {
    /// Believed pose (localisation writes, the others read).
    pub pose: Pose,
    /// Signed distance travelled by the middle-axle centre since start, metres.
    pub odometer_m: f64,
    /// A plan waiting to be picked up by goal management.
    pub new_plan: Option<Plan>,
    /// Next waypoint (goal management writes, control reads).
    pub target: Option<Waypoint>,
    /// Desired speed, m/s (goal management writes, control reads).
    pub desired_speed_mps: f64,
    /// Filtered measured speed, m/s (control writes).
    pub speed_mps: f64,
    /// Goal-management mode.
    pub mode: GoalMode,
    /// Commanded curvature (control writes, localisation reads).
    pub curvature: Curvature,
    /// Commanded direction, +1, -1 or 0 (control writes, localisation reads).
    pub direction: f64,
    /// Wheels dead reckoning is currently leaving out, servo order.
    pub excluded_wheels: [bool; WHEEL_COUNT],
    /// Localisation steps each wheel has been left out since start, servo order.
    pub exclusion_counts: [u64; WHEEL_COUNT],
    /// Required waypoints reached in the current plan.
    pub reached_required: usize,
    /// Required waypoints in the current plan.
    pub required_total: usize,
    /// Filled-in waypoints skipped.
    pub skipped: usize,
}

impl Default for NavState {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            odometer_m: 0.0,
            new_plan: None,
            target: None,
            desired_speed_mps: 0.0,
            speed_mps: 0.0,
            mode: GoalMode::Idle,
            curvature: Curvature::STRAIGHT,
            direction: 0.0,
            excluded_wheels: [false; WHEEL_COUNT],
            exclusion_counts: [0; WHEEL_COUNT],
            reached_required: 0,
            required_total: 0,
            skipped: 0,
        }
    }
}

/// A snapshot of the navigation stack for status reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NavStatus {
    /// Believed pose.
    pub pose: Pose,
    /// Goal-management mode.
    pub mode: GoalMode,
    /// Filtered measured speed, m/s.
    pub speed_mps: f64,
    /// Required waypoints reached / in the plan.
    pub reached_required: usize,
    /// Required waypoints in the plan.
    pub required_total: usize,
    /// Why the failsafe stopped the rover, if it did.
    pub failsafe: Option<FailsafeReason>,
    /// Whether the failsafe's last stop reached the servo boards.
    pub stop: StopRecord,
    /// Wheels dead reckoning is leaving out now because their encoders disagree
    /// with the others (stuck, slipping, lifted), order FL ML RL FR MR RR.
    pub excluded_wheels: [bool; WHEEL_COUNT],
    /// Localisation steps each wheel has been left out since start, same order.
    pub exclusion_counts: [u64; WHEEL_COUNT],
    /// Per-loop timing.
    pub loops: Vec<LoopStats>,
}

/// Shared state, loop statistics and the failsafe, behind one handle.
pub struct Shared {
    state: Mutex<NavState>,
    stats: Mutex<Vec<LoopStats>>,
    failsafe: Failsafe,
    running: AtomicBool,
}

impl Shared {
    /// Fresh shared state; `failsafe` stops the wheels when any loop asks.
    pub fn new(failsafe: Failsafe) -> Arc<Self> {
        Arc::new(Self {
            state: Mutex::new(NavState::default()),
            stats: Mutex::new(Vec::new()),
            failsafe,
            running: AtomicBool::new(true),
        })
    }

    /// Locks the state. A loop that panicked while holding the lock leaves the
    /// state as it was; the other loops keep using it (and the failsafe stops the
    /// wheels when the panicking loop's thread ends).
    pub fn state(&self) -> MutexGuard<'_, NavState> {
        self.state
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Publishes a new plan for goal management to pick up (the navigation side).
    pub fn publish_plan(&self, plan: Plan) {
        let mut state = self.state();
        state.required_total = plan.waypoints.iter().filter(|w| w.required).count();
        state.new_plan = Some(plan);
    }

    /// The failsafe.
    pub fn failsafe(&self) -> &Failsafe {
        &self.failsafe
    }

    /// True until [`Shared::shut_down`].
    pub fn running(&self) -> bool {
        self.running.load(Ordering::Acquire)
    }

    /// Asks every loop to end after its current cycle.
    pub fn shut_down(&self) {
        self.running.store(false, Ordering::Release);
    }

    /// Stores the latest statistics of one loop.
    pub fn record_stats(&self, stats: &LoopStats) {
        let mut all = self
            .stats
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        match all.iter_mut().find(|s| s.name == stats.name) {
            Some(slot) => *slot = stats.clone(),
            None => all.push(stats.clone()),
        }
    }

    /// A status snapshot.
    pub fn status(&self) -> NavStatus {
        let state = self.state().clone();
        let loops = self
            .stats
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .clone();
        NavStatus {
            pose: state.pose,
            mode: state.mode,
            speed_mps: state.speed_mps,
            reached_required: state.reached_required,
            required_total: state.required_total,
            failsafe: self.failsafe.reason(),
            stop: self.failsafe.stop_record(),
            excluded_wheels: state.excluded_wheels,
            exclusion_counts: state.exclusion_counts,
            loops,
        }
    }
}

//! The navigation loop on its own thread: a [`Navigator`] stepped at the
//! configured rate from the believed pose of the stack's shared state, its plans
//! published to goal management. [`NavLoop`] is the handle the agent's body (and
//! `rover-fw navigate`) holds: it hands goals over, stops, and reads the status.
//!
//! A goal or a stop is taken under the same lock a cycle publishes under, so no
//! plan of an old goal is published after a stop or a new goal was asked for.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use super::navigator::{Eyes, NavPhase, Navigator};
use crate::nav::goal::Plan;
use crate::nav::{Point, Pose};
use crate::runtime::clock::Clock;
use crate::runtime::shared::Shared;

/// Points the cameras where navigation expects them.
pub trait PanTiltServos: Send {
    /// Sets the pan and tilt servos to the navigation positions.
    fn point_for_navigation(&mut self) -> Result<(), String>;
}

/// A goal or a stop for the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Request {
    Goto { goal: Point, id: u64 },
    Stop,
}

/// What the loop reports.
#[derive(Debug, Clone, PartialEq)]
pub struct NavLoopStatus {
    /// The goal asked for last (its id counts the goals).
    pub goal_id: u64,
    /// Id of the goal the phase and the last plan belong to.
    pub phase_goal_id: u64,
    /// Its phase.
    pub phase: NavPhase,
    /// Plans made in all.
    pub plans: u32,
    /// Re-plans (blocked or exhausted paths) in all.
    pub replans: u32,
    /// Believed poses at which re-plans were made, start frame.
    pub replan_poses: Vec<Pose>,
    /// Least map distance to an obstacle from the believed pose, metres.
    pub closest_map_m: Option<f64>,
    /// Frames left off the map because the rover moved too far while they were
    /// taken.
    pub frames_dropped: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Mean time between cycles, seconds.
    pub mean_period_s: f64,
    /// Mean and largest time spent capturing, detecting and mapping, ms.
    pub perceive_ms: (f64, f64),
    /// Mean and largest time of a cycle that planned, planning only, ms.
    pub plan_ms: (f64, f64),
}

impl Default for NavLoopStatus {
    fn default() -> Self {
        Self {
            goal_id: 0,
            phase_goal_id: 0,
            phase: NavPhase::Idle,
            plans: 0,
            replans: 0,
            replan_poses: Vec::new(),
            closest_map_m: None,
            frames_dropped: 0,
            cycles: 0,
            mean_period_s: 0.0,
            perceive_ms: (0.0, 0.0),
            plan_ms: (0.0, 0.0),
        }
    }
}

struct LoopShared {
    request: Mutex<Option<Request>>,
    status: Mutex<NavLoopStatus>,
    quit: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The running navigation loop.
pub struct NavLoop {
    inner: Arc<LoopShared>,
    stack: Arc<Shared>,
    next_id: u64,
    thread: Option<JoinHandle<Navigator>>,
}

/// What the loop thread owns.
pub struct LoopParts {
    /// The step function.
    pub navigator: Navigator,
    /// Both cameras and the detector.
    pub eyes: Box<dyn Eyes + Send>,
    /// The pan-tilt unit, pointed at each new goal.
    pub servos: Option<Box<dyn PanTiltServos>>,
    /// Cycles per second.
    pub rate_hz: f64,
}

impl NavLoop {
    /// Starts the loop's thread on `stack`'s shared state.
    pub fn start(
        parts: LoopParts,
        stack: Arc<Shared>,
        clock: Arc<dyn Clock>,
    ) -> std::io::Result<Self> {
        let inner = Arc::new(LoopShared {
            request: Mutex::new(None),
            status: Mutex::new(NavLoopStatus::default()),
            quit: AtomicBool::new(false),
        });
        let thread = {
            let (inner, stack) = (Arc::clone(&inner), Arc::clone(&stack));
            std::thread::Builder::new()
                .name("navigation".into())
                .spawn(move || run(parts, &inner, &stack, clock.as_ref()))?
        };
        Ok(Self {
            inner,
            stack,
            next_id: 0,
            thread: Some(thread),
        })
    }

    /// Drives to `goal` (start frame) from the next cycle on; returns its id.
    pub fn goto(&mut self, goal: Point) -> u64 {
        self.next_id += 1;
        let id = self.next_id;
        *lock(&self.inner.request) = Some(Request::Goto { goal, id });
        lock(&self.inner.status).goal_id = id;
        id
    }

    /// Forgets the goal and publishes the empty plan, under the publishing lock.
    pub fn stop(&mut self) {
        let mut request = lock(&self.inner.request);
        *request = Some(Request::Stop);
        self.stack.publish_plan(Plan::default());
    }

    /// The loop's status now.
    pub fn status(&self) -> NavLoopStatus {
        lock(&self.inner.status).clone()
    }

    /// Ends the loop and hands back its navigator (with the map it made); `None`
    /// when the loop's thread panicked.
    pub fn finish(mut self) -> Option<Navigator> {
        self.inner.quit.store(true, Ordering::Release);
        self.thread.take()?.join().ok()
    }
}

impl Drop for NavLoop {
    fn drop(&mut self) {
        self.inner.quit.store(true, Ordering::Release);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Running means of the loop's timings.
#[derive(Default)]
struct Timing {
    periods: u64,
    period_sum_s: f64,
    perceive: (u64, f64, f64),
    plan: (u64, f64, f64),
}

fn add(slot: &mut (u64, f64, f64), ms: f64) {
    slot.0 += 1;
    slot.1 += ms;
    slot.2 = slot.2.max(ms);
}

fn mean(slot: (u64, f64, f64)) -> (f64, f64) {
    (slot.1 / slot.0.max(1) as f64, slot.2)
}

fn run(mut parts: LoopParts, inner: &LoopShared, stack: &Shared, clock: &dyn Clock) -> Navigator {
    let period = Duration::from_secs_f64(1.0 / parts.rate_hz);
    let now = || clock.now();
    let mut goal_id = 0;
    let mut timing = Timing::default();
    let mut last_start: Option<Duration> = None;
    let mut due = clock.now();
    while !inner.quit.load(Ordering::Acquire) && stack.running() {
        clock.sleep_until(due);
        let start = clock.now();
        due = (due + period).max(start);
        if let Some(last) = last_start.replace(start) {
            timing.periods += 1;
            timing.period_sum_s += start.saturating_sub(last).as_secs_f64();
        }
        take_request(&mut parts, inner, &mut goal_id);
        let pose_now = || stack.state().pose;
        let report = parts.navigator.step(&pose_now, parts.eyes.as_mut(), &now);
        let pose = pose_now();
        {
            // Publish only if no new goal or stop came in while the cycle ran.
            let request = lock(&inner.request);
            if request.is_none()
                && let Some(plan) = report.publish
            {
                stack.publish_plan(plan);
            }
        }
        if report.perceive > Duration::ZERO {
            add(&mut timing.perceive, report.perceive.as_secs_f64() * 1e3);
        }
        if report.planned.is_some() {
            add(&mut timing.plan, report.plan.as_secs_f64() * 1e3);
        }
        tracing::debug!(goal_id, phase = ?report.phase, planned = ?report.planned, "navigation: cycle");
        let mut status = lock(&inner.status);
        if report.planned.is_some() && parts.navigator.replans() > status.replans {
            status.replan_poses.push(pose);
        }
        status.phase_goal_id = goal_id;
        status.phase = report.phase;
        status.plans = parts.navigator.plans();
        status.replans = parts.navigator.replans();
        status.closest_map_m = parts.navigator.closest_approach_m();
        status.frames_dropped = parts.navigator.frames_dropped();
        status.cycles += 1;
        status.mean_period_s = timing.period_sum_s / timing.periods.max(1) as f64;
        status.perceive_ms = mean(timing.perceive);
        status.plan_ms = mean(timing.plan);
    }
    parts.navigator
}

/// Takes the request waiting, if any, into the navigator.
fn take_request(parts: &mut LoopParts, inner: &LoopShared, goal_id: &mut u64) {
    let request = lock(&inner.request).take();
    match request {
        Some(Request::Goto { goal, id }) => {
            *goal_id = id;
            if let Some(servos) = parts.servos.as_mut()
                && let Err(err) = servos.point_for_navigation()
            {
                tracing::warn!(%err, "navigation: cannot point the cameras");
            }
            parts.navigator.set_goal(goal);
        }
        Some(Request::Stop) => parts.navigator.stop(),
        None => {}
    }
}

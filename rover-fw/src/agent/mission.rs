//! What the rover does with the executive's commands: the agent's state machine,
//! with no sockets, threads or clock in it (time comes in with every call).
//!
//! - **Goto** drives to the goal through goal management and reports `Arrived`
//!   once within the arrival tolerance; a new Goto replaces the old one at once.
//! - **Stop** stops the wheels now and holds them.
//! - **Execute** runs the task type's entry of the task table: a routine, a timed
//!   stand-in, or a refusal; an unknown type fails at once with a reason, never
//!   hangs.
//! - **Link timeout** (spec/protocol.md, "Link safety"): no valid frame for
//!   `link_timeout` holds the wheels; when frames come again the rover reports
//!   (an Update at once) and waits: it never resumes the old Goto by itself.
//! - **Faults** (a device that keeps failing, a loop overrunning): the failsafe has
//!   stopped the wheels; the executive is told with a task failure naming the fault
//!   (the protocol has no fault message), for the task under way or, with no task,
//!   as a failure of task [`NO_TASK`] of type `GOTO`; every later Goto and Execute
//!   is refused the same way.
//! - **A Goto that cannot be driven** (the navigation loop found no path): the
//!   wheels are held and the executive told with a failure of task [`NO_TASK`] of
//!   type `GOTO` naming why; the next command is taken as usual.

use std::collections::BTreeMap;
use std::time::Duration;

use protocol::message::REASON_LEN;
use protocol::{Name, Outcome, ToAgent, ToExecutive, Update};

use super::energy::EnergyMeter;
use crate::config::TaskKind;
use crate::nav::heading::wrap_angle;
use crate::nav::pose::{Point, Pose};

/// The task number of a fault report that concerns no task (a Goto, or an idle
/// rover): the executive has no task of that number and only logs it.
pub const NO_TASK: u32 = u32::MAX;
/// The task type of a fault report that concerns no task.
pub const GOTO_TASK_TYPE: &str = "GOTO";
/// Farthest goal a Goto may name from where the rover is, metres: far beyond what
/// dead reckoning reaches, and it bounds the plan goal management fills in.
pub const MAX_GOTO_DISTANCE_M: f64 = 1000.0;

/// The settings the state machine works with.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionRules {
    /// No valid frame for this long holds the wheels.
    pub link_timeout: Duration,
    /// A Goto is done within this distance of its goal, m.
    pub arrival_tolerance_m: f64,
    /// Time between two Updates.
    pub update_period: Duration,
}

/// One task type the rover knows.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskEntry {
    /// What it does.
    pub kind: TaskKind,
    /// What it costs, charged when it ends.
    pub energy: f64,
}

/// What the rover is doing.
#[derive(Debug, Clone, PartialEq)]
pub enum Activity {
    /// Nothing commanded; wheels held.
    Idle,
    /// Driving to a Goto's goal.
    Driving {
        /// The goal, mission frame.
        goal: Point,
    },
    /// Running a task, wheels held.
    Executing {
        /// Its type.
        task_type: Name,
        /// Its number.
        task: u32,
    },
    /// Stopped by a Stop.
    Stopped,
    /// Stopped because the link went silent; waits for a new command.
    LinkLost,
    /// Stopped by a fault; refuses every command.
    Faulted(String),
}

/// What the rover's state reads now.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Time since the agent started.
    pub now: Duration,
    /// Believed pose, mission frame.
    pub pose: Pose,
    /// Measured speed, m/s.
    pub speed_mps: f64,
    /// Signed distance driven since start, m.
    pub odometer_m: f64,
    /// Goal management has done the current plan (its last waypoint reached).
    pub plan_done: bool,
    /// Why the failsafe stopped the rover, once it has.
    pub fault: Option<String>,
    /// Why the current Goto cannot be driven (the navigation loop found no way
    /// and holds the wheels); unlike a fault, later commands are taken.
    pub drive_failure: Option<String>,
}

/// A task to start.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskStart {
    /// Its type.
    pub task_type: Name,
    /// Its number.
    pub task: u32,
    /// What to do.
    pub kind: TaskKind,
}

/// What the state machine asks the rest of the agent to do.
// A few effects a step, moved once: not worth boxing the message.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Plan from the current pose to `goal` and drive.
    Drive {
        /// The goal, mission frame.
        goal: Point,
    },
    /// Stop the wheels now and keep them stopped.
    Hold,
    /// Send a message to the executive.
    Send(ToExecutive),
    /// Start a task (the wheels are held).
    StartTask(TaskStart),
    /// Cancel the task under way; it ends with a failure.
    CancelTask,
}

/// The agent's state machine.
#[derive(Debug)]
pub struct Mission {
    rules: MissionRules,
    tasks: BTreeMap<String, TaskEntry>,
    activity: Activity,
    energy: EnergyMeter,
    last_frame_at: Duration,
    link_lost: bool,
    next_update_at: Duration,
    last_tick_at: Option<Duration>,
    pose: Pose,
    speed_mps: f64,
}

impl Mission {
    /// A rover that has just started: idle, the link clock starting now.
    pub fn new(
        rules: MissionRules,
        tasks: BTreeMap<String, TaskEntry>,
        energy: EnergyMeter,
        now: Duration,
    ) -> Self {
        Self {
            rules,
            tasks,
            activity: Activity::Idle,
            energy,
            last_frame_at: now,
            link_lost: false,
            next_update_at: now,
            last_tick_at: None,
            pose: Pose::default(),
            speed_mps: 0.0,
        }
    }

    /// What the rover is doing.
    pub fn activity(&self) -> &Activity {
        &self.activity
    }

    /// Energy left.
    pub fn energy(&self) -> f64 {
        self.energy.left()
    }

    /// Whether the link is taken for lost (no valid frame for the link timeout).
    pub fn link_lost(&self) -> bool {
        self.link_lost
    }

    /// A link (re)connected: its silence is counted from now.
    pub fn on_link_up(&mut self, now: Duration) {
        self.last_frame_at = self.last_frame_at.max(now);
    }

    /// A valid frame from the executive.
    pub fn on_message(&mut self, now: Duration, message: ToAgent) -> Vec<Effect> {
        let mut out = Vec::new();
        self.last_frame_at = now;
        if self.link_lost {
            self.link_lost = false;
            tracing::info!(
                activity = ?self.activity,
                "link: the executive is heard again; holding until commanded"
            );
            // Report at once, and wait: the old Goto is not resumed.
            self.next_update_at = now;
        }
        match message {
            ToAgent::Goto { x, y } => self.goto(Point::new(f64::from(x), f64::from(y)), &mut out),
            ToAgent::Stop => self.stop(&mut out),
            ToAgent::Execute { task_type, task } => self.execute(task_type, task, &mut out),
            ToAgent::ApprovalRequest { task, .. } => {
                tracing::warn!(task, "approval request sent to a rover: ignored");
            }
            ToAgent::Schedule { actions } => {
                tracing::debug!(actions = actions.len(), "schedule received");
            }
            ToAgent::Heartbeat { .. } | ToAgent::Welcome { .. } => {}
        }
        out
    }

    fn goto(&mut self, goal: Point, out: &mut Vec<Effect>) {
        if let Activity::Faulted(fault) = &self.activity {
            let reason = format!("faulted: {fault}");
            out.push(fault_report(GOTO_TASK_TYPE, NO_TASK, &reason));
            return;
        }
        let distance = self.pose.position().distance_to(goal);
        // A NaN distance (a goal the decoder let through) is refused as well.
        if distance.is_nan() || distance > MAX_GOTO_DISTANCE_M {
            tracing::warn!(?goal, distance, "goto refused: too far");
            let reason = format!("goal {distance:.0} m away, limit {MAX_GOTO_DISTANCE_M:.0} m");
            out.push(fault_report(GOTO_TASK_TYPE, NO_TASK, &reason));
            return;
        }
        self.cancel_task(out);
        tracing::info!(?goal, "goto");
        self.activity = Activity::Driving { goal };
        out.push(Effect::Drive { goal });
    }

    fn stop(&mut self, out: &mut Vec<Effect>) {
        self.cancel_task(out);
        out.push(Effect::Hold);
        if !matches!(self.activity, Activity::Faulted(_)) {
            tracing::info!("stop");
            self.activity = Activity::Stopped;
        }
    }

    fn execute(&mut self, task_type: Name, task: u32, out: &mut Vec<Effect>) {
        if let Activity::Faulted(fault) = &self.activity {
            let reason = format!("faulted: {fault}");
            out.push(fault_report(&task_type, task, &reason));
            return;
        }
        let Some(entry) = self.tasks.get(task_type.as_str()) else {
            let known: Vec<&str> = self.tasks.keys().map(String::as_str).collect();
            tracing::warn!(%task_type, task, "execute: unknown task type");
            let reason = format!("unknown task type {task_type}; known: {}", known.join(" "));
            out.push(fault_report(&task_type, task, &reason));
            return;
        };
        if let TaskKind::Refused(reason) = &entry.kind {
            tracing::warn!(%task_type, task, %reason, "execute: refused");
            out.push(fault_report(&task_type, task, reason));
            return;
        }
        let kind = entry.kind.clone();
        self.cancel_task(out);
        // Tasks run where the rover is: it stops first.
        out.push(Effect::Hold);
        out.push(Effect::StartTask(TaskStart {
            task_type: task_type.clone(),
            task,
            kind,
        }));
        self.activity = Activity::Executing { task_type, task };
    }

    fn cancel_task(&mut self, out: &mut Vec<Effect>) {
        if matches!(self.activity, Activity::Executing { .. }) {
            out.push(Effect::CancelTask);
            self.activity = Activity::Idle;
        }
    }

    /// A task ended (after its image, if any, was sent): reports it and charges
    /// its energy.
    pub fn on_task_done(&mut self, task_type: &Name, task: u32, outcome: Outcome) -> Vec<Effect> {
        let energy = self
            .tasks
            .get(task_type.as_str())
            .map_or(0.0, |entry| entry.energy);
        self.energy.charge(energy);
        match &outcome {
            Outcome::Success => tracing::info!(%task_type, task, "task done"),
            Outcome::Failure(reason) => tracing::warn!(%task_type, task, %reason, "task failed"),
        }
        if matches!(&self.activity, Activity::Executing { task: t, .. } if *t == task) {
            self.activity = Activity::Idle;
        }
        vec![Effect::Send(ToExecutive::TaskCompletion {
            task_type: task_type.clone(),
            task,
            outcome,
        })]
    }

    /// Time passes: the link timeout, arrival, faults, energy and Updates.
    pub fn tick(&mut self, obs: &Observation) -> Vec<Effect> {
        let mut out = Vec::new();
        self.pose = obs.pose;
        self.speed_mps = obs.speed_mps;
        let dt_s = self
            .last_tick_at
            .replace(obs.now)
            .map_or(0.0, |last| (obs.now.saturating_sub(last)).as_secs_f64());
        self.energy.step(dt_s, obs.odometer_m);
        if let Some(fault) = &obs.fault {
            self.on_fault(fault, &mut out);
        }
        self.watch_link(obs.now, &mut out);
        if let (Activity::Driving { goal }, Some(reason)) =
            (self.activity.clone(), &obs.drive_failure)
        {
            tracing::warn!(?goal, %reason, "goto failed");
            self.activity = Activity::Idle;
            out.push(Effect::Hold);
            out.push(fault_report(
                GOTO_TASK_TYPE,
                NO_TASK,
                &format!("goto failed: {reason}"),
            ));
        }
        if let Activity::Driving { goal } = self.activity
            && (obs.plan_done
                || obs.pose.position().distance_to(goal) <= self.rules.arrival_tolerance_m)
        {
            tracing::info!(?goal, pose = ?obs.pose, "arrived");
            self.activity = Activity::Idle;
            out.push(Effect::Hold);
            out.push(Effect::Send(ToExecutive::Arrived {
                x: obs.pose.x as f32,
                y: obs.pose.y as f32,
            }));
        }
        if obs.now >= self.next_update_at {
            out.push(Effect::Send(ToExecutive::Update(self.update())));
            // Late ticks do not make up missed Updates with a burst.
            self.next_update_at = (self.next_update_at + self.rules.update_period).max(obs.now);
        }
        out
    }

    fn on_fault(&mut self, fault: &str, out: &mut Vec<Effect>) {
        if matches!(self.activity, Activity::Faulted(_)) {
            return;
        }
        tracing::error!(%fault, "fault: the rover is stopped and refuses commands until restarted");
        let (task_type, task) = match &self.activity {
            Activity::Executing { task_type, task } => (task_type.to_string(), *task),
            _ => (GOTO_TASK_TYPE.to_owned(), NO_TASK),
        };
        if matches!(self.activity, Activity::Executing { .. }) {
            out.push(Effect::CancelTask);
        }
        out.push(Effect::Hold);
        out.push(fault_report(&task_type, task, &format!("fault: {fault}")));
        self.activity = Activity::Faulted(fault.to_owned());
    }

    fn watch_link(&mut self, now: Duration, out: &mut Vec<Effect>) {
        let silent = now.saturating_sub(self.last_frame_at);
        if self.link_lost || silent <= self.rules.link_timeout {
            return;
        }
        self.link_lost = true;
        tracing::warn!(
            silent_s = silent.as_secs_f64(),
            activity = ?self.activity,
            "link timeout: no valid frame from the executive; wheels stopped, holding"
        );
        out.push(Effect::Hold);
        if matches!(self.activity, Activity::Driving { .. } | Activity::Idle) {
            self.activity = Activity::LinkLost;
        }
    }

    /// The Update as of the last tick.
    pub fn update(&self) -> Update {
        Update {
            x: self.pose.x as f32,
            y: self.pose.y as f32,
            heading: wrap_angle(self.pose.heading) as f32,
            speed: self.speed_mps as f32,
            energy: self.energy.left() as f32,
            astronaut: None,
        }
    }
}

/// A task failure carrying `reason`, cut to what the message holds.
fn fault_report(task_type: &str, task: u32, reason: &str) -> Effect {
    Effect::Send(ToExecutive::TaskCompletion {
        task_type: protocol::name(task_type)
            .or_else(|| protocol::name(GOTO_TASK_TYPE))
            .unwrap_or_default(),
        task,
        outcome: Outcome::Failure(reason_text(reason)),
    })
}

/// `reason` cut at a character boundary to the longest a failure carries.
pub fn reason_text(reason: &str) -> heapless::String<REASON_LEN> {
    let mut out = heapless::String::new();
    for c in reason.chars() {
        if out.push(c).is_err() {
            break;
        }
    }
    out
}

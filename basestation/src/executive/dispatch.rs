//! Dispatch: each agent's next step is sent only when its preconditions hold
//! (thesis 3.3: coalition partners arrived, prerequisite tasks done), and the
//! executive learns when a traverse ends from the agent's report or its position.

use std::collections::BTreeSet;

use protocol::{ActionKind, ToAgent};

use super::core::{Effect, Executive};
use super::event::{ExecEvent, ReplanReason};
use super::outgoing;
use super::state::{Active, LinkState, Step, StepKind, TaskStatus, distance, steps_of};
use crate::ids::AgentId;
use crate::planner::plan::Plan;
use crate::planner::scenario::AgentSpec;
use crate::planner::{PlanError, PlanOutcome};

/// The plan being carried out and the planning cycle that replaces it: what the
/// dispatch rules below keep between inputs.
#[derive(Debug, Default)]
pub(super) struct Dispatch {
    /// The plan applied last.
    plan: Option<Plan>,
    /// The planning under way, if any.
    planning: Option<Planning>,
    /// A re-plan asked for while planning was under way; it starts when that ends.
    deferred: Option<ReplanReason>,
    /// Generation of the newest planning request; results of older ones are ignored.
    generation: u64,
    /// The agents as the planning under way was given them (positions, energies).
    planning_agents: Vec<AgentSpec>,
    /// The agents as the plan applied last was made from.
    plan_agents: Vec<AgentSpec>,
    /// Makespan of the first plan, s.
    planned_makespan_s: Option<f64>,
    /// Mission time when the first plan was applied: the mission's start.
    started_s: Option<f64>,
    /// Every re-plan applied: its reason and time limit, s.
    replans: Vec<(ReplanReason, f64)>,
}

/// A planning request under way.
#[derive(Debug, Clone)]
struct Planning {
    /// Its generation.
    generation: u64,
    /// Why it was asked for.
    reason: ReplanReason,
    /// When it was asked for, mission s: a re-plan's steps start from there.
    asked_s: f64,
}

impl Dispatch {
    /// The plan applied last.
    pub(super) fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }

    /// Whether planning is under way.
    pub(super) fn is_planning(&self) -> bool {
        self.planning.is_some()
    }

    /// Whether the team has neither a plan nor planning under way.
    pub(super) fn is_unplanned(&self) -> bool {
        self.plan.is_none() && self.planning.is_none()
    }

    /// Whether a plan stands and nothing is planned or waits to be: the mission can
    /// end only then.
    pub(super) fn is_settled(&self) -> bool {
        self.plan.is_some() && self.planning.is_none() && self.deferred.is_none()
    }

    /// Remembers `reason` to re-plan for once the planning under way ends (the latest
    /// reason wins).
    pub(super) fn defer(&mut self, reason: ReplanReason) {
        self.deferred = Some(reason);
    }

    /// Starts a planning request for `reason` at mission time `asked_s`, made from
    /// `agents`; returns its generation.
    pub(super) fn begin(
        &mut self,
        reason: ReplanReason,
        asked_s: f64,
        agents: Vec<AgentSpec>,
    ) -> u64 {
        self.generation += 1;
        self.planning = Some(Planning {
            generation: self.generation,
            reason,
            asked_s,
        });
        self.planning_agents = agents;
        self.generation
    }

    /// Ends the planning under way if `generation` is its own: its reason and when it
    /// was asked for. `None` for a result of an older request, which is ignored.
    pub(super) fn finish(&mut self, generation: u64) -> Option<(ReplanReason, f64)> {
        let planning = self.planning.as_ref()?;
        if planning.generation != generation {
            return None;
        }
        let done = self.planning.take()?;
        Some((done.reason, done.asked_s))
    }

    /// The re-plan deferred while planning was under way, if any.
    pub(super) fn take_deferred(&mut self) -> Option<ReplanReason> {
        self.deferred.take()
    }

    /// Records a plan's figures: the first plan's makespan and start, or a re-plan's
    /// reason and budget.
    fn count(&mut self, reason: &ReplanReason, makespan_s: f64, origin_s: f64, budget_s: f64) {
        if *reason == ReplanReason::Initial && self.planned_makespan_s.is_none() {
            self.planned_makespan_s = Some(makespan_s);
            self.started_s = Some(origin_s);
        } else {
            self.replans.push((reason.clone(), budget_s));
        }
    }

    /// `plan` is the one carried out from now on, made from the agents the planning
    /// was given.
    fn adopt(&mut self, plan: Plan) {
        self.plan = Some(plan);
        self.plan_agents = std::mem::take(&mut self.planning_agents);
    }

    /// The agent `id` as the plan applied last found it.
    pub(super) fn planned_agent(&self, id: &str) -> Option<&AgentSpec> {
        self.plan_agents.iter().find(|b| b.id == id)
    }

    /// Makespan of the first plan, s.
    pub(super) fn planned_makespan_s(&self) -> Option<f64> {
        self.planned_makespan_s
    }

    /// Mission time when the first plan was applied.
    pub(super) fn started_s(&self) -> Option<f64> {
        self.started_s
    }

    /// Every re-plan applied: its reason and time limit, s.
    pub(super) fn replans(&self) -> &[(ReplanReason, f64)] {
        &self.replans
    }
}

impl Executive {
    /// Sends every step whose preconditions hold.
    pub(super) fn dispatch_ready(&mut self) {
        // One pass may free preconditions for the next (a solo task after a goto).
        for _ in 0..4 {
            let mut progressed = false;
            for i in 0..self.agents.len() {
                progressed |= self.dispatch_one(i);
            }
            if !progressed {
                break;
            }
        }
    }

    fn dispatch_one(&mut self, i: usize) -> bool {
        let a = &self.agents[i];
        if !a.available() || a.current.is_some() || a.link != LinkState::Connected {
            return false;
        }
        if self.waits_for_helper(i) {
            return false;
        }
        let Some(step) = a.queue.front().cloned() else {
            return false;
        };
        match &step.kind {
            StepKind::Goto { .. } | StepKind::Rescue { .. } => {
                self.agents[i].queue.pop_front();
                self.start_step(i, step);
                true
            }
            StepKind::Task { task, members } => {
                if self.tasks[*task].status != TaskStatus::Pending {
                    // Done or given up since the plan was made: skip it.
                    self.agents[i].queue.pop_front();
                    return true;
                }
                if self.dispatch.is_planning() || !self.task_ready(*task, members) {
                    return false;
                }
                let members = members.clone();
                let task = *task;
                for m in &members {
                    if let Some(j) = self.agent_index(m) {
                        let s = self.agents[j]
                            .queue
                            .pop_front()
                            .unwrap_or_else(|| step.clone());
                        self.start_step(j, s);
                    }
                }
                self.tasks[task].status = TaskStatus::Running {
                    members: members.clone(),
                    reported: BTreeSet::new(),
                };
                let id = self.tasks[task].id.clone();
                self.event(ExecEvent::TaskStarted {
                    task: id,
                    agents: members,
                });
                true
            }
        }
    }

    /// Prerequisites done, and every member idle at this very task.
    fn task_ready(&self, task: usize, members: &[AgentId]) -> bool {
        let after_done = self.scenario.tasks[task].after.iter().all(|dep| {
            self.task_index(dep)
                .is_some_and(|k| self.tasks[k].status == TaskStatus::Done)
        });
        after_done
            && members.iter().all(|m| {
                self.agent_index(m).is_some_and(|j| {
                    let b = &self.agents[j];
                    b.available()
                        && b.link == LinkState::Connected
                        && b.current.is_none()
                        && matches!(b.queue.front(), Some(Step { kind: StepKind::Task { task: t, .. }, .. }) if *t == task)
                })
            })
    }

    pub(super) fn start_step(&mut self, i: usize, step: Step) {
        let id = self.agents[i].id.clone();
        let message = self.command_for(&step);
        self.agents[i].progress.reset();
        self.agents[i].delay_s = 0.0;
        let planned_start_s = step.planned_start_s;
        self.agents[i].current = Some(Active {
            step,
            started_s: self.mission_s(),
        });
        match message {
            Some(message) => {
                self.event(ExecEvent::Dispatched {
                    agent: id.clone(),
                    command: describe(&message),
                    planned_start_s,
                });
                self.send(&id, message);
            }
            // The agent never moves on it: the stall check plans around it.
            None => self.event(ExecEvent::NotSent {
                agent: id,
                reason: "its next step has no command the link can carry (a goal off the map \
                         or a task type too long for a name)"
                    .into(),
            }),
        }
    }

    /// A Goto taken back while under way: its arrival report may still come.
    fn remember_superseded(&mut self, i: usize, step: &Step) {
        if let StepKind::Goto { to } = step.kind {
            self.agents[i].superseded_goal = Some(to);
        }
    }

    fn command_for(&self, step: &Step) -> Option<ToAgent> {
        match &step.kind {
            StepKind::Goto { to } => outgoing::goto(*to),
            StepKind::Rescue { target } => {
                let t = self.agent_index(target)?;
                outgoing::goto(self.agents[t].pos)
            }
            StepKind::Task { task, .. } => {
                let spec = &self.scenario.tasks[*task];
                Some(ToAgent::Execute {
                    task_type: protocol::name(&spec.kind)?,
                    task: *task as u32,
                })
            }
        }
    }

    /// Sends the current step's command again after a reconnect.
    pub(super) fn resend_current(&mut self, i: usize) {
        let Some(active) = &self.agents[i].current else {
            return;
        };
        if let Some(m) = self.command_for(&active.step) {
            let id = self.agents[i].id.clone();
            self.send(&id, m);
        }
        self.send_schedule(i);
    }

    /// Checks whether the agent's traverse is over (explicit report or position).
    pub(super) fn on_arrival(&mut self, i: usize, reported: bool) {
        let tol = self.cfg.monitor.arrival_tolerance_m;
        let Some(active) = &self.agents[i].current else {
            return;
        };
        let pos = self.agents[i].pos;
        let (goal, target) = match &active.step.kind {
            StepKind::Goto { to } => (*to, None),
            StepKind::Rescue { target } => match self.agent_index(target) {
                Some(t) => (self.agents[t].pos, Some(t)),
                None => return,
            },
            StepKind::Task { .. } => return,
        };
        let remaining = distance(pos, goal);
        let t = self.mission_s();
        self.agents[i].progress.record(t, remaining);
        if reported
            && remaining > 2.0 * tol + 1.0
            && let Some(old) = self.agents[i].superseded_goal.take()
            && distance(pos, old) <= 2.0 * tol + 1.0
        {
            // The report of the Goto taken back, crossing the new one on the link.
            return;
        }
        // A rescuer reports arrival at the goal it was sent to; the astronaut may have
        // moved a little since, so its report counts within twice the tolerance.
        // A Goto's own arrival report ends it wherever the agent stopped.
        let arrived = remaining <= tol
            || (reported && target.is_none())
            || (reported && remaining <= 2.0 * tol + 1.0);
        if !arrived {
            return;
        }
        let Some(active) = self.agents[i].current.take() else {
            return;
        };
        self.agents[i].superseded_goal = None;
        let id = self.agents[i].id.clone();
        match target {
            None => self.event(ExecEvent::Arrived {
                agent: id,
                planned_end_s: active.step.planned_end_s,
            }),
            Some(t) => self.help_arrived(i, t),
        }
    }

    /// Stops the agent's current step: a task under way goes back to pending and its
    /// partners are released.
    pub(super) fn abort_current(&mut self, i: usize) {
        let Some(active) = self.agents[i].current.take() else {
            return;
        };
        self.remember_superseded(i, &active.step);
        let id = self.agents[i].id.clone();
        if let StepKind::Task { task, .. } = active.step.kind {
            let others = self.running_members(task);
            self.tasks[task].status = TaskStatus::Pending;
            for m in others.iter().filter(|m| **m != id) {
                if let Some(j) = self.agent_index(m) {
                    self.agents[j].current = None;
                    self.send(m, ToAgent::Stop);
                }
            }
        }
        if self.agents[i].link == LinkState::Connected {
            self.send(&id, ToAgent::Stop);
        }
    }

    pub(super) fn on_planned(&mut self, generation: u64, result: Result<PlanOutcome, PlanError>) {
        let Some((reason, origin_s)) = self.dispatch.finish(generation) else {
            return;
        };
        // The team waits, unmoving, for its first plan: that plan starts when it is
        // applied. A re-plan starts from the state it was given, when it was asked.
        let origin_s = if reason == ReplanReason::Initial {
            self.mission_s()
        } else {
            origin_s
        };
        match result {
            Ok(outcome) => self.apply_plan(outcome, reason, origin_s),
            Err(error) => self.event(ExecEvent::PlanFailed {
                error: error.to_string(),
            }),
        }
        if let Some(next) = self.dispatch.take_deferred() {
            self.start_planning(next);
        }
    }

    fn apply_plan(&mut self, outcome: PlanOutcome, reason: ReplanReason, origin_s: f64) {
        let plan = outcome.plan;
        let index = |id: &str| self.task_index(id);
        let queues: Vec<_> = self
            .agents
            .iter()
            .map(|a| steps_of(&plan, a.id.as_str(), origin_s, index))
            .collect();
        for (i, mut queue) in queues.into_iter().enumerate() {
            let keep = match &self.agents[i].current {
                Some(active) => match (&active.step.kind, queue.front().map(|s| &s.kind)) {
                    (StepKind::Task { .. }, _) => true,
                    (StepKind::Goto { to }, Some(StepKind::Goto { to: next })) => {
                        distance(*to, *next) < 1e-3
                    }
                    (StepKind::Rescue { target }, Some(StepKind::Rescue { target: next })) => {
                        target == next
                    }
                    _ => false,
                },
                None => false,
            };
            if keep
                && !matches!(
                    self.agents[i].current.as_ref().map(|a| &a.step.kind),
                    Some(StepKind::Task { .. })
                )
            {
                // The step under way is the new plan's first: it carries on.
                // Lateness is judged from the new plan's start: the time already spent
                // is in the new plan's state, not a delay against it.
                if let (Some(active), Some(first)) =
                    (self.agents[i].current.as_mut(), queue.pop_front())
                {
                    active.started_s = first.planned_start_s;
                    active.step = first;
                }
            }
            let dropped = if keep {
                None
            } else {
                self.agents[i].current.take()
            };
            if let Some(active) = &dropped {
                self.remember_superseded(i, &active.step);
            }
            if dropped.is_some() && queue.is_empty() {
                let id = self.agents[i].id.clone();
                self.send(&id, ToAgent::Stop);
            }
            self.agents[i].queue = queue;
        }
        for action in &plan.actions {
            if let Some(k) = action.task().and_then(|id| self.task_index(id)) {
                self.tasks[k].planned_end_s = Some(origin_s + action.end_s());
            }
        }
        let budget_s = match reason {
            ReplanReason::Emergency => self.cfg.planner.emergency_s,
            _ => self.cfg.planner.replan_s,
        };
        (self.dispatch).count(&reason, plan.makespan_s, origin_s, budget_s);
        self.event(ExecEvent::PlanApplied {
            reason,
            tasks: plan.tasks_done,
            makespan_s: plan.makespan_s,
            planning_ms: plan.elapsed_ms,
        });
        for w in outcome.warnings {
            self.event(ExecEvent::PlanFailed { error: w });
        }
        self.effects
            .push(Effect::PlanApplied(Box::new(plan.clone())));
        self.dispatch.adopt(plan);
        for i in 0..self.agents.len() {
            if self.agents[i].link == LinkState::Connected {
                self.send_schedule(i);
            }
        }
    }

    /// Sends the agent its planned steps, as an astronaut's screen lists them.
    pub(super) fn send_schedule(&mut self, i: usize) {
        let shifts = self.step_shifts();
        let a = &self.agents[i];
        let mut actions = heapless::Vec::new();
        // The step under way ends late by the predicted delay; later steps move by
        // their shift.
        let current = a.current.iter().map(|c| (&c.step, 0.0, a.delay_s));
        let queued = a
            .queue
            .iter()
            .zip(shifts.get(i).into_iter().flatten())
            .map(|(st, sh)| (st, *sh, *sh));
        for (s, start_shift, end_shift) in current.chain(queued) {
            let (kind, task, at) = match &s.kind {
                StepKind::Goto { to } => (ActionKind::Goto, None, *to),
                StepKind::Task { task, members } => (
                    if members.len() > 1 {
                        ActionKind::Cooperate
                    } else {
                        ActionKind::Execute
                    },
                    Some(*task as u32),
                    self.scenario.tasks[*task].position,
                ),
                StepKind::Rescue { target } => {
                    let at = self
                        .agent_index(target)
                        .map_or(a.pos, |t| self.agents[t].pos);
                    (ActionKind::Rescue, None, at)
                }
            };
            let entry = outgoing::scheduled(
                kind,
                task,
                at,
                s.planned_start_s + start_shift,
                s.planned_end_s + end_shift,
            );
            if actions.push(entry).is_err() {
                break;
            }
        }
        let id = a.id.clone();
        self.send(&id, ToAgent::Schedule { actions });
    }
}

/// A command as one short line.
pub fn describe(m: &ToAgent) -> String {
    match m {
        ToAgent::Goto { x, y } => format!("goto ({x:.1}, {y:.1})"),
        ToAgent::Execute { task_type, task } => format!("execute {task_type} #{task}"),
        ToAgent::Stop => "stop".into(),
        ToAgent::ApprovalRequest { task, image } => format!("approve #{task} (image {image})"),
        ToAgent::Schedule { actions } => format!("schedule of {} actions", actions.len()),
        ToAgent::Heartbeat { time_ms } => format!("heartbeat {time_ms}"),
        ToAgent::Welcome { .. } => "welcome".into(),
    }
}

//! Dispatch: each agent's next step is sent only when its preconditions hold
//! (thesis 3.3: coalition partners arrived, prerequisite tasks done), and the
//! executive learns when a traverse ends from the agent's report or its position.

use std::collections::BTreeSet;

use protocol::{ActionKind, ToAgent};

use super::core::{Effect, Executive};
use super::event::{ExecEvent, ReplanReason};
use super::outgoing;
use super::state::{Active, LinkState, Step, StepKind, TaskStatus, distance, steps_of};
use crate::planner::{PlanError, PlanOutcome};

impl Executive {
    /// Sends every step whose preconditions hold.
    pub(super) fn dispatch(&mut self) {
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
                if self.planning.is_some() || !self.task_ready(*task, members) {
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
    fn task_ready(&self, task: usize, members: &[String]) -> bool {
        let after_done = self.scenario.tasks[task].after.iter().all(|dep| {
            self.tasks
                .iter()
                .find(|t| &t.id == dep)
                .is_some_and(|t| t.status == TaskStatus::Done)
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
        let id = self.agents[i].spec.id.clone();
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
            let id = self.agents[i].spec.id.clone();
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
        let id = self.agents[i].spec.id.clone();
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
        let id = self.agents[i].spec.id.clone();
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
        let Some((current, reason, origin_s)) = self.planning.clone() else {
            return;
        };
        if generation != current {
            return;
        }
        self.planning = None;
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
        if let Some(next) = self.pending_replan.take() {
            self.start_planning(next);
        }
    }

    fn apply_plan(&mut self, outcome: PlanOutcome, reason: ReplanReason, origin_s: f64) {
        let plan = outcome.plan;
        let index = |id: &str| self.scenario.tasks.iter().position(|t| t.id == id);
        let queues: Vec<_> = self
            .agents
            .iter()
            .map(|a| steps_of(&plan, &a.spec.id, origin_s, index))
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
                let id = self.agents[i].spec.id.clone();
                self.send(&id, ToAgent::Stop);
            }
            self.agents[i].queue = queue;
        }
        for action in &plan.actions {
            if let Some(k) = action
                .task()
                .and_then(|id| self.scenario.tasks.iter().position(|t| t.id == id))
            {
                self.tasks[k].planned_end_s = Some(origin_s + action.end_s());
            }
        }
        if reason == ReplanReason::Initial && self.planned_makespan_s.is_none() {
            self.planned_makespan_s = Some(plan.makespan_s);
            self.started_s = Some(origin_s);
        } else {
            let budget = match reason {
                ReplanReason::Emergency => self.cfg.planner.emergency_s,
                _ => self.cfg.planner.replan_s,
            };
            self.replans.push((reason.clone(), budget));
        }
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
        self.plan = Some(plan);
        self.plan_agents = std::mem::take(&mut self.planning_agents);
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
        let id = a.spec.id.clone();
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

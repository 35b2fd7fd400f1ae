//! The executive's decisions as a plain state machine: inputs in, effects out, time
//! injected (copper-rs style). The tokio runner around it only moves bytes and runs
//! the planner; every rule of thesis 3.3 and 4.2.4 lives here and in its sibling
//! modules, and is unit-tested without sockets.

use std::collections::{BTreeSet, HashMap, VecDeque};

use protocol::{FiniteValues, HelpType, Outcome, ToAgent, ToExecutive};

use super::approval::Approvals;
use super::contingency::Contingencies;
use super::dispatch::{Dispatch, describe};
use super::event::{ExecEvent, MissionSummary, ReplanReason, TimedEvent};
use super::outgoing::MAX_COORD_M;
use super::state::{AgentState, LinkState, TaskState, TaskStatus};
use crate::ids::{AgentId, TaskId};
use crate::mission::{MonitorConfig, PlannerConfig};
use crate::planner::plan::Plan;
use crate::planner::scenario::Scenario;
use crate::planner::{Branching, Budget, PlanError, PlanOutcome};

/// Events kept for the snapshot.
const RECENT_EVENTS: usize = 64;

/// What the executive is told.
#[derive(Debug)]
pub enum Input {
    /// An agent registered.
    Connected {
        /// The agent its Hello named.
        agent: AgentId,
        /// The link server's number for this connection: a later disconnection of an
        /// older connection of the same agent is told apart by it.
        conn: u64,
        /// The peer's address (or serial device), for the log.
        peer: String,
    },
    /// An agent's connection closed.
    Disconnected {
        /// The agent whose connection closed.
        agent: AgentId,
        /// The connection that closed (see [`Input::Connected`]).
        conn: u64,
        /// Why it closed, for the log.
        reason: String,
    },
    /// A link was refused.
    Refused {
        /// The peer's address (or serial device).
        peer: String,
        /// Why it was refused, for the log.
        reason: String,
    },
    /// A message from an agent, decoded at wall time `at_s`.
    Message {
        /// The registered agent the link delivered it for.
        agent: AgentId,
        /// The message as the link decoded it.
        message: ToExecutive,
        /// When it was decoded, wall s since the executive started.
        at_s: f64,
    },
    /// The monitor's 10 Hz tick.
    Tick,
    /// A planning request finished.
    Planned {
        /// The request's generation.
        generation: u64,
        /// The planner's result, or why it made none (logged as a failed plan).
        result: Result<PlanOutcome, PlanError>,
    },
}

/// A planning request for the runner.
#[derive(Debug, Clone)]
pub struct PlanRequest {
    /// Results of older generations are ignored.
    pub generation: u64,
    /// The scenario as the mission stands.
    pub scenario: Scenario,
    /// Time limit and search settings.
    pub budget: Budget,
    /// Why the team is planned, which also sets the budget.
    pub reason: ReplanReason,
}

/// What the executive wants done.
// Effects live for one `handle` call; boxing the large ones would only add allocations.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Effect {
    /// Send a message to an agent.
    Send {
        /// The agent to send it to (dropped when it has no link).
        agent: AgentId,
        /// The message; finite by construction (see [`super::outgoing`]).
        message: ToAgent,
    },
    /// Start planning (cancelling any planning under way).
    Plan(PlanRequest),
    /// Something to log and show.
    Event(TimedEvent),
    /// A plan was applied: log it.
    PlanApplied(Box<Plan>),
    /// The mission is over.
    Finished(MissionSummary),
}

/// Executive settings.
#[derive(Debug, Clone)]
pub struct ExecConfig {
    /// Mission clock rate against the wall clock.
    pub speedup: f64,
    /// Planner budgets.
    pub planner: PlannerConfig,
    /// Monitor and link timing.
    pub monitor: MonitorConfig,
    /// Wait at most this long (wall s) for the whole team before planning without the
    /// missing agents.
    pub team_timeout_s: f64,
}

/// The coordination executive (thesis 3.3).
pub struct Executive {
    pub(super) cfg: ExecConfig,
    pub(super) scenario: Scenario,
    pub(super) agents: Vec<AgentState>,
    /// Each agent's index in `agents` (the scenario's order).
    agent_ids: HashMap<AgentId, usize>,
    pub(super) tasks: Vec<TaskState>,
    /// Each task's index in `tasks` and the scenario (its number on the link).
    task_ids: HashMap<TaskId, usize>,
    /// The plan carried out and the planning cycle.
    pub(super) dispatch: Dispatch,
    pub(super) now_s: f64,
    pub(super) effects: Vec<Effect>,
    pub(super) recent: VecDeque<TimedEvent>,
    /// Requests waiting for an astronaut's yes/no, and the images they carry.
    pub(super) approvals: Approvals,
    /// Help requests and lateness, as far as they outlive one input.
    pub(super) contingencies: Contingencies,
    pub(super) finished: bool,
    last_heartbeat_s: f64,
}

impl Executive {
    /// An executive for `scenario`, waiting for its team.
    pub fn new(scenario: Scenario, cfg: ExecConfig) -> Self {
        let window = cfg.monitor.late_window_s * cfg.speedup;
        let agents: Vec<AgentState> = scenario
            .agents
            .iter()
            .map(|a| AgentState::new(a.clone(), window))
            .collect();
        let agent_ids = (agents.iter().enumerate())
            .map(|(i, a)| (a.id.clone(), i))
            .collect();
        let tasks: Vec<TaskState> = scenario
            .tasks
            .iter()
            .map(|t| TaskState {
                id: TaskId::from(&t.id),
                status: TaskStatus::Pending,
                failures: 0,
                planned_end_s: None,
                actual_end_s: None,
            })
            .collect();
        let task_ids = (tasks.iter().enumerate())
            .map(|(k, t)| (t.id.clone(), k))
            .collect();
        let contingencies = Contingencies::new(agents.len());
        Self {
            cfg,
            scenario,
            agents,
            agent_ids,
            tasks,
            task_ids,
            dispatch: Dispatch::default(),
            now_s: 0.0,
            effects: Vec::new(),
            recent: VecDeque::new(),
            approvals: Approvals::default(),
            contingencies,
            finished: false,
            last_heartbeat_s: 0.0,
        }
    }

    /// Mission time, s: wall time times the speed-up.
    pub fn mission_s(&self) -> f64 {
        self.now_s * self.cfg.speedup
    }

    /// Whether the mission has ended.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Handles one input at wall time `now_s` (seconds since the executive started)
    /// and returns what must be done.
    pub fn handle(&mut self, now_s: f64, input: Input) -> Vec<Effect> {
        self.now_s = self.now_s.max(now_s);
        match input {
            Input::Connected { agent, conn, peer } => self.on_connected(agent.as_str(), conn, peer),
            Input::Disconnected {
                agent,
                conn,
                reason,
            } => self.on_disconnected(agent.as_str(), conn, reason),
            Input::Refused { peer, reason } => self.event(ExecEvent::LinkRefused { peer, reason }),
            Input::Message {
                agent,
                message,
                at_s,
            } => self.on_message(agent.as_str(), message, at_s),
            Input::Tick => self.on_tick(),
            Input::Planned { generation, result } => self.on_planned(generation, result),
        }
        if !self.finished {
            self.dispatch_ready();
            self.check_finished();
        }
        std::mem::take(&mut self.effects)
    }

    pub(super) fn event(&mut self, event: ExecEvent) {
        let timed = TimedEvent {
            t_s: self.mission_s(),
            event,
        };
        if self.recent.len() == RECENT_EVENTS {
            self.recent.pop_front();
        }
        self.recent.push_back(timed.clone());
        self.effects.push(Effect::Event(timed));
    }

    /// Sends `message` to `agent`. The constructors in [`super::outgoing`] make every
    /// message finite; one that is not anyway is withheld and logged, never sent: a
    /// text-framed agent would lose its link over it.
    pub(super) fn send(&mut self, agent: &AgentId, message: ToAgent) {
        if !message.is_finite() {
            self.event(ExecEvent::NotSent {
                agent: agent.clone(),
                reason: format!("{} holds a value that is not finite", describe(&message)),
            });
            return;
        }
        self.effects.push(Effect::Send {
            agent: agent.clone(),
            message,
        });
    }

    /// The index in `agents` of the agent named `id`, if the scenario has it.
    pub(super) fn agent_index(&self, id: &(impl AsRef<str> + ?Sized)) -> Option<usize> {
        self.agent_ids.get(id.as_ref()).copied()
    }

    /// The index in `tasks` (and the scenario) of the task named `id`, if any.
    pub(super) fn task_index(&self, id: &(impl AsRef<str> + ?Sized)) -> Option<usize> {
        self.task_ids.get(id.as_ref()).copied()
    }

    fn on_connected(&mut self, agent: &str, conn: u64, peer: String) {
        let Some(i) = self.agent_index(agent) else {
            return;
        };
        let was = self.agents[i].link;
        let a = &mut self.agents[i];
        a.link = LinkState::Connected;
        a.conn = Some(conn);
        a.last_heard_s = self.now_s;
        self.event(ExecEvent::AgentConnected {
            agent: agent.into(),
            peer,
        });
        match was {
            LinkState::Lost => {
                self.event(ExecEvent::AgentBack {
                    agent: agent.into(),
                });
                self.request_plan(ReplanReason::AgentBack);
            }
            // Re-attached to its place: the command of its current step, sent afresh
            // (nothing queued for the old link is replayed).
            LinkState::Disconnected => {
                self.resend_current(i);
                self.resend_approvals(i);
            }
            // A latecomer to a mission already planned (or being planned) without it
            // joins the team.
            LinkState::Absent if !self.dispatch.is_unplanned() => {
                self.request_plan(ReplanReason::AgentBack)
            }
            _ => {}
        }
        if self.dispatch.is_unplanned() && self.team_complete() {
            self.request_plan(ReplanReason::Initial);
        }
    }

    fn on_disconnected(&mut self, agent: &str, conn: u64, reason: String) {
        let Some(i) = self.agent_index(agent) else {
            return;
        };
        if self.agents[i].conn != Some(conn) {
            return;
        }
        self.agents[i].conn = None;
        if self.agents[i].link == LinkState::Connected {
            self.agents[i].link = LinkState::Disconnected;
        }
        self.event(ExecEvent::AgentDisconnected {
            agent: agent.into(),
            reason,
        });
    }

    fn team_complete(&self) -> bool {
        self.agents.iter().all(|a| a.link == LinkState::Connected)
    }

    fn on_message(&mut self, agent: &str, message: ToExecutive, at_s: f64) {
        let Some(i) = self.agent_index(agent) else {
            return;
        };
        if let Some(reason) = unusable(&message) {
            // Counted by the event; the agent's last good state stands.
            self.event(ExecEvent::MessageDropped {
                agent: agent.into(),
                reason: reason.into(),
            });
            return;
        }
        let silent_s = self.now_s - self.agents[i].last_heard_s;
        self.agents[i].last_heard_s = self.now_s;
        if self.agents[i].link == LinkState::Lost {
            self.agents[i].link = LinkState::Connected;
            self.event(ExecEvent::AgentBack {
                agent: agent.into(),
            });
            self.request_plan(ReplanReason::AgentBack);
        }
        let mut was_stopped = silent_s > self.cfg.monitor.link_timeout_s
            && self.agents[i].link == LinkState::Connected;
        match message {
            ToExecutive::Update(u) => self.on_update(i, &u, at_s),
            ToExecutive::Arrived { x, y } => {
                self.agents[i].pos = [f64::from(x), f64::from(y)];
                self.on_arrival(i, true);
            }
            ToExecutive::TaskCompletion { task, outcome, .. } => {
                self.on_completion(i, task as usize, outcome)
            }
            ToExecutive::Image(chunk) => {
                let now_ms = (self.now_s * 1e3) as u64;
                (self.approvals).accept_chunk(&self.agents[i].id, &chunk, now_ms);
            }
            ToExecutive::Answer { task, yes } => self.on_answer(i, task as usize, yes),
            // A Hello on a live link: the agent restarted behind a link that stayed up
            // (a serial radio) and has forgotten its command and any question.
            ToExecutive::Hello(_) => {
                was_stopped = false;
                self.event(ExecEvent::Resent {
                    agent: agent.into(),
                    reason: "said Hello again".into(),
                });
                self.resend_current(i);
                self.resend_approvals(i);
            }
        }
        // Its own link timeout stopped it, and it never resumes an old Goto by itself
        // (spec/protocol.md): a traverse still under way after this message goes again.
        if was_stopped
            && self.agents[i]
                .current
                .as_ref()
                .is_some_and(|c| c.step.is_motion())
        {
            self.event(ExecEvent::Resent {
                agent: agent.into(),
                reason: format!("silent for {silent_s:.1} s"),
            });
            self.resend_current(i);
        }
    }

    fn on_update(&mut self, i: usize, u: &protocol::Update, at_s: f64) {
        let a = &mut self.agents[i];
        a.pos = [f64::from(u.x), f64::from(u.y)];
        a.heading = f64::from(u.heading);
        a.energy = f64::from(u.energy);
        a.reported = true;
        self.check_moving_again(i);
        if let Some(status) = &u.astronaut {
            let help = if status.require_help {
                status.help.clone()
            } else {
                None
            };
            let left = status.disabled;
            self.on_astronaut_status(i, help, left, at_s);
        }
        self.on_arrival(i, false);
    }

    fn on_astronaut_status(&mut self, i: usize, help: Option<HelpType>, left: bool, at_s: f64) {
        if left && !self.agents[i].left {
            self.agents[i].left = true;
            let id = self.agents[i].id.clone();
            self.event(ExecEvent::AstronautLeft { astronaut: id });
            self.abort_current(i);
            self.agents[i].queue.clear();
            self.request_plan(ReplanReason::AstronautLeft);
        }
        if !left && self.agents[i].left {
            // Back in the plan (thesis 7.1, "Leave plan" undone): planned in again.
            self.agents[i].left = false;
            let id = self.agents[i].id.clone();
            self.event(ExecEvent::AstronautRejoined { astronaut: id });
            self.request_plan(ReplanReason::AstronautRejoined);
        }
        if !self.contingencies.help_changed(i, &help) {
            return;
        }
        match help {
            Some(h) => self.on_help(i, h, at_s),
            None => self.cancel_help(i),
        }
    }

    /// The astronaut `i` no longer asks for what it asked: whoever was coming stops,
    /// and the team is re-planned.
    pub(super) fn cancel_help(&mut self, i: usize) {
        if self.agents[i].help_open.take().is_some() {
            let id = self.agents[i].id.clone();
            self.event(ExecEvent::HelpCancelled {
                astronaut: id.clone(),
            });
            self.release_helpers_of(&id);
            self.request_plan(ReplanReason::HelpCancelled);
        }
    }

    fn on_tick(&mut self) {
        if self.now_s - self.last_heartbeat_s >= self.cfg.monitor.heartbeat_s {
            self.last_heartbeat_s = self.now_s;
            let time_ms = (self.mission_s() * 1e3) as u64;
            let live: Vec<AgentId> = self
                .agents
                .iter()
                .filter(|a| a.link == LinkState::Connected)
                .map(|a| a.id.clone())
                .collect();
            for id in live {
                self.send(&id, ToAgent::Heartbeat { time_ms });
            }
        }
        if self.dispatch.is_unplanned() && self.now_s >= self.cfg.team_timeout_s {
            if self.agents.iter().any(|a| a.link == LinkState::Connected) {
                self.request_plan(ReplanReason::Initial);
            }
            return;
        }
        self.check_timeouts();
        self.check_approvals();
        self.check_lateness();
    }

    fn check_timeouts(&mut self) {
        for i in 0..self.agents.len() {
            let a = &self.agents[i];
            let silent = self.now_s - a.last_heard_s;
            if matches!(a.link, LinkState::Connected | LinkState::Disconnected)
                && silent > self.cfg.monitor.agent_timeout_s
            {
                self.agents[i].link = LinkState::Lost;
                let id = self.agents[i].id.clone();
                self.event(ExecEvent::AgentLost { agent: id.clone() });
                self.abort_current(i);
                self.agents[i].queue.clear();
                if self.agents[i].is_astronaut() {
                    self.release_helpers_of(&id);
                }
                self.request_plan(ReplanReason::AgentLost);
            }
        }
    }

    /// Starts planning, or remembers to re-plan once the planning under way ends; an
    /// emergency never waits.
    pub(super) fn request_plan(&mut self, reason: ReplanReason) {
        if self.finished {
            return;
        }
        if self.dispatch.is_planning() && !reason.is_emergency() && reason != ReplanReason::Initial
        {
            self.dispatch.defer(reason);
            return;
        }
        self.start_planning(reason);
    }

    pub(super) fn start_planning(&mut self, reason: ReplanReason) {
        let limit_s = match reason {
            ReplanReason::Initial => self.cfg.planner.initial_s,
            ReplanReason::Emergency => self.cfg.planner.emergency_s,
            _ => self.cfg.planner.replan_s,
        };
        let scenario = self.replan_scenario();
        let generation =
            (self.dispatch).begin(reason.clone(), self.mission_s(), scenario.agents.clone());
        self.event(ExecEvent::PlanStarted {
            reason: reason.clone(),
            budget_s: limit_s,
        });
        let budget = Budget {
            time_limit: crate::mission::Mission::budget(limit_s),
            branching: Branching::Widening { max: usize::MAX },
            seed: self.cfg.planner.seed.wrapping_add(generation),
            threads: self.cfg.planner.threads,
            max_expansions: None,
        };
        self.effects.push(Effect::Plan(PlanRequest {
            generation,
            scenario,
            budget,
            reason,
        }));
    }

    fn check_finished(&mut self) {
        if !self.dispatch.is_settled() {
            return;
        }
        let busy = self
            .agents
            .iter()
            .any(|a| a.available() && (a.current.is_some() || !a.queue.is_empty()));
        let rescuing = self.agents.iter().any(|a| a.current.is_some());
        let open = self.tasks.iter().any(|t| {
            matches!(
                t.status,
                TaskStatus::Running { .. } | TaskStatus::AwaitingApproval { .. }
            )
        });
        if busy || rescuing || open {
            return;
        }
        self.finished = true;
        let summary = self.summary();
        self.event(ExecEvent::MissionComplete {
            tasks_done: summary.tasks_done,
            tasks_total: summary.tasks_total,
        });
        self.effects.push(Effect::Finished(summary));
    }

    /// The mission's figures so far.
    pub fn summary(&self) -> MissionSummary {
        MissionSummary {
            tasks_done: self
                .tasks
                .iter()
                .filter(|t| t.status == TaskStatus::Done)
                .count(),
            tasks_total: self.tasks.len(),
            planned_makespan_s: self.dispatch.planned_makespan_s().unwrap_or(0.0),
            // From the first plan on, as the planned makespan counts.
            actual_makespan_s: self.mission_s() - self.dispatch.started_s().unwrap_or(0.0),
            replans: self.dispatch.replans().len(),
            replan_budgets: self.dispatch.replans().to_vec(),
            abandoned: self
                .tasks
                .iter()
                .filter(|t| t.status == TaskStatus::Abandoned)
                .map(|t| t.id.to_string())
                .collect(),
        }
    }

    pub(super) fn on_completion(&mut self, i: usize, task: usize, outcome: Outcome) {
        let id = self.agents[i].id.clone();
        let Some(state) = self.tasks.get_mut(task) else {
            return;
        };
        let TaskStatus::Running { members, reported } = &mut state.status else {
            return;
        };
        if !members.contains(&id) {
            return;
        }
        match outcome {
            Outcome::Success => {
                reported.insert(id);
                if reported.len() == members.len() {
                    let members = members.clone();
                    self.task_finished(task, &members);
                }
            }
            Outcome::Failure(reason) => {
                let members = members.clone();
                self.task_failed(task, &members, &id, reason.as_str());
            }
        }
    }

    /// Members' steps end; the task waits for approval or is done.
    fn task_finished(&mut self, task: usize, members: &[AgentId]) {
        for m in members {
            if let Some(j) = self.agent_index(m) {
                self.agents[j].current = None;
            }
        }
        if self.scenario.tasks[task].approval {
            self.ask_approval(task, members);
            return;
        }
        self.mark_done(task);
    }

    pub(super) fn mark_done(&mut self, task: usize) {
        let t = &mut self.tasks[task];
        t.status = TaskStatus::Done;
        t.actual_end_s = Some(self.now_s * self.cfg.speedup);
        let planned_end_s = t.planned_end_s.unwrap_or(0.0);
        let id = t.id.clone();
        self.event(ExecEvent::TaskDone {
            task: id,
            planned_end_s,
        });
    }

    /// A failed task goes back to pending (or is abandoned after the retries the
    /// mission allows) and the team is re-planned. The agent keeps its competences: the
    /// thesis's executive dropped them after one failure, which it names as a flaw.
    pub(super) fn task_failed(
        &mut self,
        task: usize,
        members: &[AgentId],
        who: &AgentId,
        reason: &str,
    ) {
        for m in members {
            if let Some(j) = self.agent_index(m) {
                if self.agents[j].current.is_some() && m != who {
                    self.send(m, ToAgent::Stop);
                }
                self.agents[j].current = None;
            }
        }
        let t = &mut self.tasks[task];
        t.failures += 1;
        let attempt = t.failures;
        let give_up = attempt > self.cfg.monitor.max_task_retries;
        t.status = if give_up {
            TaskStatus::Abandoned
        } else {
            TaskStatus::Pending
        };
        let id = t.id.clone();
        self.event(ExecEvent::TaskFailed {
            task: id.clone(),
            agent: who.clone(),
            reason: reason.into(),
            attempt,
        });
        if give_up {
            self.event(ExecEvent::TaskAbandoned { task: id });
        }
        self.request_plan(ReplanReason::TaskFailed);
    }

    /// Members of `task` that had started it, other than those listed as done.
    pub(super) fn running_members(&self, task: usize) -> Vec<AgentId> {
        match &self.tasks[task].status {
            TaskStatus::Running { members, reported } => members
                .iter()
                .filter(|m| !reported.contains(*m))
                .cloned()
                .collect(),
            _ => Vec::new(),
        }
    }

    /// The ids of agents that must not act in a re-plan.
    pub(super) fn disabled_ids(&self) -> BTreeSet<AgentId> {
        self.agents
            .iter()
            .filter(|a| {
                matches!(a.link, LinkState::Lost | LinkState::Absent)
                    || a.left
                    || a.holding
                    || a.stalled_at.is_some()
            })
            .map(|a| a.id.clone())
            .collect()
    }
}

/// Why a message from an agent cannot be used, if it cannot: a value that is not
/// finite, or a position off any map a mission has.
fn unusable(message: &ToExecutive) -> Option<&'static str> {
    let (x, y) = match message {
        ToExecutive::Update(u) => (u.x, u.y),
        ToExecutive::Arrived { x, y } => (*x, *y),
        _ => return None,
    };
    if !message.is_finite() {
        return Some("a value is not finite");
    }
    let far = |v: f32| f64::from(v).abs() > MAX_COORD_M;
    (far(x) || far(y)).then_some("a position more than 100 km from the mission origin")
}

//! What the executive decides and sees, as events for the log, the terminal and the UI.

use serde::Serialize;

use crate::ids::{AgentId, TaskId};

/// Why the team is (re-)planned (thesis 3.3 and 4.2.4).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplanReason {
    /// The first plan, once the team is complete.
    Initial,
    /// An astronaut asked for emergency help.
    Emergency,
    /// An astronaut asked for a tool (a competence).
    ToolHelp,
    /// A help request was cancelled.
    HelpCancelled,
    /// An astronaut left the plan.
    AstronautLeft,
    /// An astronaut who had left the plan is back in it.
    AstronautRejoined,
    /// A task failed.
    TaskFailed,
    /// An agent went silent.
    AgentLost,
    /// A lost agent came back.
    AgentBack,
    /// An agent runs later than the threshold.
    Late,
}

impl ReplanReason {
    /// Whether the re-plan uses the short emergency budget.
    pub fn is_emergency(&self) -> bool {
        matches!(self, Self::Emergency)
    }
}

/// One executive event.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ExecEvent {
    /// An agent registered on the link.
    AgentConnected {
        /// The agent its Hello named.
        agent: AgentId,
        /// The peer address (or serial device) it connected from.
        peer: String,
    },
    /// An agent's link closed.
    AgentDisconnected {
        /// The agent whose connection closed.
        agent: AgentId,
        /// Why the connection closed, as the link server says.
        reason: String,
    },
    /// The step under way was sent to an agent again: it said Hello on a live link
    /// (a restart) or was silent past its own link timeout (it has stopped).
    Resent {
        /// The agent sent its step again.
        agent: AgentId,
        /// What made the resend necessary.
        reason: String,
    },
    /// A message with an unusable value (a non-finite position, speed or energy)
    /// was dropped.
    MessageDropped {
        /// The agent whose message was dropped.
        agent: AgentId,
        /// What made the message unusable.
        reason: String,
    },
    /// A link was refused at registration.
    LinkRefused {
        /// The peer address (or serial device) refused.
        peer: String,
        /// Why registration refused it.
        reason: String,
    },
    /// Planning started.
    PlanStarted {
        /// Why the team is planned.
        reason: ReplanReason,
        /// The planner's time limit for this request, s.
        budget_s: f64,
    },
    /// A plan was applied.
    PlanApplied {
        /// Why it was made.
        reason: ReplanReason,
        /// Tasks it does.
        tasks: usize,
        /// Its makespan from the moment it was requested, s.
        makespan_s: f64,
        /// Search time, ms.
        planning_ms: f64,
    },
    /// Planning failed; the old plan stays.
    PlanFailed {
        /// What the planner said.
        error: String,
    },
    /// A command was sent.
    Dispatched {
        /// The agent the command went to.
        agent: AgentId,
        /// What was sent.
        command: String,
        /// When the plan said it would start, mission s.
        planned_start_s: f64,
    },
    /// A traverse ended.
    Arrived {
        /// The agent that reached its goal.
        agent: AgentId,
        /// Planned arrival, mission s.
        planned_end_s: f64,
    },
    /// A task started.
    TaskStarted {
        /// The task started, by its scenario name.
        task: TaskId,
        /// The coalition that does it, as the plan names it.
        agents: Vec<AgentId>,
    },
    /// A task was done (and approved when it needs it).
    TaskDone {
        /// The task done, by its scenario name.
        task: TaskId,
        /// Planned end, mission s.
        planned_end_s: f64,
    },
    /// A task failed.
    TaskFailed {
        /// The task that failed, by its scenario name.
        task: TaskId,
        /// Who reported it.
        agent: AgentId,
        /// Why, as the member reported it.
        reason: String,
        /// Failures of this task so far.
        attempt: u32,
    },
    /// A task failed more often than the retry policy allows and is given up.
    TaskAbandoned {
        /// The task given up, by its scenario name.
        task: TaskId,
    },
    /// An approval was asked of an astronaut.
    ApprovalRequested {
        /// The task whose result is to be approved.
        task: TaskId,
        /// Who was asked.
        astronaut: AgentId,
        /// The image id sent with the request (0: none).
        image: u32,
    },
    /// No astronaut could be asked (all busy, rescued or gone): the result is accepted
    /// so the mission goes on, and the log says so.
    ApprovalSkipped {
        /// The task accepted without an answer.
        task: TaskId,
    },
    /// The astronaut asked can no longer answer; the request moves on.
    ApprovalWithdrawn {
        /// The task whose approval moves on.
        task: TaskId,
        /// Who had been asked.
        astronaut: AgentId,
        /// Why: lost, left the plan, needs help.
        reason: String,
    },
    /// An astronaut answered.
    ApprovalAnswered {
        /// The task answered for.
        task: TaskId,
        /// Whether the astronaut accepted the result.
        yes: bool,
    },
    /// An astronaut asked for help.
    HelpRequested {
        /// The astronaut asking.
        astronaut: AgentId,
        /// `emergency` or the competence.
        help: String,
    },
    /// A help request was refused: it came from an agent that is no astronaut, or the
    /// tool asked for is no competence name, reads as the emergency kind, or no other
    /// agent of the team holds it. The asker carries on with its plan, and the
    /// request never reaches the planner.
    HelpRefused {
        /// The agent that asked (an astronaut, unless the refusal says otherwise).
        astronaut: AgentId,
        /// The competence asked for, as received.
        help: String,
        /// Why, as the astronaut's interface shows it.
        reason: String,
    },
    /// A helper was sent to an astronaut.
    HelperSent {
        /// The life-support agent sent.
        agent: AgentId,
        /// The astronaut it goes to.
        target: AgentId,
        /// From the help message's arrival to the helper's new Goto, ms.
        latency_ms: f64,
    },
    /// The helper reached the astronaut.
    HelpArrived {
        /// The helper that arrived.
        agent: AgentId,
        /// The astronaut it reached.
        target: AgentId,
        /// From the request to the arrival, mission s.
        wait_s: f64,
    },
    /// A help request was withdrawn.
    HelpCancelled {
        /// The astronaut who no longer asks.
        astronaut: AgentId,
    },
    /// An astronaut left the plan.
    AstronautLeft {
        /// The astronaut who left.
        astronaut: AgentId,
    },
    /// An astronaut who had left the plan is back in it.
    AstronautRejoined {
        /// The astronaut back in the plan.
        astronaut: AgentId,
    },
    /// An agent went silent for longer than the agent timeout.
    AgentLost {
        /// The agent that went silent.
        agent: AgentId,
    },
    /// A lost agent is back.
    AgentBack {
        /// The agent heard from again.
        agent: AgentId,
    },
    /// An agent runs late.
    Late {
        /// The late agent.
        agent: AgentId,
        /// Predicted delay of its current step against the plan, mission s.
        delay_s: f64,
        /// `shift` (dependent actions wait) or `replan`.
        action: String,
    },
    /// An agent stood still on its traverse until it was later than the re-plan
    /// threshold: the team is re-planned without it until it moves again.
    Stalled {
        /// The agent planned around.
        agent: AgentId,
        /// Its predicted delay when it was planned around, mission s.
        delay_s: f64,
    },
    /// A stalled agent moved again and is planned back in.
    MovingAgain {
        /// The agent planned in again.
        agent: AgentId,
    },
    /// A command could not be sent: a value in it is no usable number (a goal that
    /// is not a point of the map), or it does not fit the link.
    NotSent {
        /// The agent the command was for.
        agent: AgentId,
        /// What could not be sent, and why.
        reason: String,
    },
    /// A message to an agent found its link too far behind: the link was closed, and
    /// the agent is sent its step afresh when it reconnects.
    OutboxFull {
        /// The agent whose link was closed.
        agent: AgentId,
    },
    /// The mission ended.
    MissionComplete {
        /// Tasks done (and approved where needed).
        tasks_done: usize,
        /// Tasks in the scenario.
        tasks_total: usize,
    },
}

/// An event with its mission time, as logged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimedEvent {
    /// When it happened, mission s.
    pub t_s: f64,
    /// What happened (flattened into the log record beside `t_s`).
    #[serde(flatten)]
    pub event: ExecEvent,
}

/// The end of a mission, as `demo --json` prints it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionSummary {
    /// Tasks done (and approved where needed).
    pub tasks_done: usize,
    /// Tasks in the scenario.
    pub tasks_total: usize,
    /// Makespan of the first plan, s.
    pub planned_makespan_s: f64,
    /// Mission time at the end, s.
    pub actual_makespan_s: f64,
    /// Plans after the first.
    pub replans: usize,
    /// Every re-plan's reason and time limit, s.
    pub replan_budgets: Vec<(ReplanReason, f64)>,
    /// Tasks given up.
    pub abandoned: Vec<String>,
}

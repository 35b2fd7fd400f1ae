//! What the executive decides and sees, as events for the log, the terminal and the UI.

use serde::Serialize;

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
        /// Agent id.
        agent: String,
        /// Where from.
        peer: String,
    },
    /// An agent's link closed.
    AgentDisconnected {
        /// Agent id.
        agent: String,
        /// Why.
        reason: String,
    },
    /// The step under way was sent to an agent again: it said Hello on a live link
    /// (a restart) or was silent past its own link timeout (it has stopped).
    Resent {
        /// Agent id.
        agent: String,
        /// Why.
        reason: String,
    },
    /// A message with an unusable value (a non-finite position, speed or energy)
    /// was dropped.
    MessageDropped {
        /// Agent id.
        agent: String,
        /// Why.
        reason: String,
    },
    /// A link was refused at registration.
    LinkRefused {
        /// Where from.
        peer: String,
        /// Why.
        reason: String,
    },
    /// Planning started.
    PlanStarted {
        /// Why.
        reason: ReplanReason,
        /// Time limit, s.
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
        /// Agent id.
        agent: String,
        /// What was sent.
        command: String,
        /// When the plan said it would start, mission s.
        planned_start_s: f64,
    },
    /// A traverse ended.
    Arrived {
        /// Agent id.
        agent: String,
        /// Planned arrival, mission s.
        planned_end_s: f64,
    },
    /// A task started.
    TaskStarted {
        /// Task id.
        task: String,
        /// The coalition.
        agents: Vec<String>,
    },
    /// A task was done (and approved when it needs it).
    TaskDone {
        /// Task id.
        task: String,
        /// Planned end, mission s.
        planned_end_s: f64,
    },
    /// A task failed.
    TaskFailed {
        /// Task id.
        task: String,
        /// Who reported it.
        agent: String,
        /// Why.
        reason: String,
        /// Failures of this task so far.
        attempt: u32,
    },
    /// A task failed more often than the retry policy allows and is given up.
    TaskAbandoned {
        /// Task id.
        task: String,
    },
    /// An approval was asked of an astronaut.
    ApprovalRequested {
        /// Task id.
        task: String,
        /// Who was asked.
        astronaut: String,
        /// Image id.
        image: u32,
    },
    /// No astronaut could be asked (all busy, rescued or gone): the result is accepted
    /// so the mission goes on, and the log says so.
    ApprovalSkipped {
        /// Task id.
        task: String,
    },
    /// The astronaut asked can no longer answer; the request moves on.
    ApprovalWithdrawn {
        /// Task id.
        task: String,
        /// Who had been asked.
        astronaut: String,
        /// Why: lost, left the plan, needs help.
        reason: String,
    },
    /// An astronaut answered.
    ApprovalAnswered {
        /// Task id.
        task: String,
        /// The answer.
        yes: bool,
    },
    /// An astronaut asked for help.
    HelpRequested {
        /// Astronaut id.
        astronaut: String,
        /// `emergency` or the competence.
        help: String,
    },
    /// A help request was refused: it came from an agent that is no astronaut, or the
    /// tool asked for is no competence name, reads as the emergency kind, or no other
    /// agent of the team holds it. The asker carries on with its plan, and the
    /// request never reaches the planner.
    HelpRefused {
        /// Astronaut id.
        astronaut: String,
        /// The competence asked for, as received.
        help: String,
        /// Why, as the astronaut's interface shows it.
        reason: String,
    },
    /// A helper was sent to an astronaut.
    HelperSent {
        /// The helper.
        agent: String,
        /// The astronaut.
        target: String,
        /// From the help message's arrival to the helper's new Goto, ms.
        latency_ms: f64,
    },
    /// The helper reached the astronaut.
    HelpArrived {
        /// The helper.
        agent: String,
        /// The astronaut.
        target: String,
        /// From the request to the arrival, mission s.
        wait_s: f64,
    },
    /// A help request was withdrawn.
    HelpCancelled {
        /// Astronaut id.
        astronaut: String,
    },
    /// An astronaut left the plan.
    AstronautLeft {
        /// Astronaut id.
        astronaut: String,
    },
    /// An astronaut who had left the plan is back in it.
    AstronautRejoined {
        /// Astronaut id.
        astronaut: String,
    },
    /// An agent went silent for longer than the agent timeout.
    AgentLost {
        /// Agent id.
        agent: String,
    },
    /// A lost agent is back.
    AgentBack {
        /// Agent id.
        agent: String,
    },
    /// An agent runs late.
    Late {
        /// Agent id.
        agent: String,
        /// Predicted delay of its current step against the plan, mission s.
        delay_s: f64,
        /// `shift` (dependent actions wait) or `replan`.
        action: String,
    },
    /// An agent stood still on its traverse until it was later than the re-plan
    /// threshold: the team is re-planned without it until it moves again.
    Stalled {
        /// Agent id.
        agent: String,
        /// Its predicted delay when it was planned around, mission s.
        delay_s: f64,
    },
    /// A stalled agent moved again and is planned back in.
    MovingAgain {
        /// Agent id.
        agent: String,
    },
    /// A command could not be sent: a value in it is no usable number (a goal that
    /// is not a point of the map), or it does not fit the link.
    NotSent {
        /// Agent id.
        agent: String,
        /// What could not be sent, and why.
        reason: String,
    },
    /// A message to an agent found its link too far behind: the link was closed, and
    /// the agent is sent its step afresh when it reconnects.
    OutboxFull {
        /// Agent id.
        agent: String,
    },
    /// The mission ended.
    MissionComplete {
        /// Tasks done.
        tasks_done: usize,
        /// Tasks in the scenario.
        tasks_total: usize,
    },
}

/// An event with its mission time, as logged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimedEvent {
    /// Mission time, s.
    pub t_s: f64,
    /// The event.
    #[serde(flatten)]
    pub event: ExecEvent,
}

/// The end of a mission, as `demo --json` prints it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionSummary {
    /// Tasks done.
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

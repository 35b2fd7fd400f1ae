//! The rules a plan can break, one [`Violation`] each, with the text `check-plan`
//! prints for it.

use std::fmt;

use crate::planner::plan::Action;

/// Which action of a plan a [`Violation`] is about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ActionRef {
    /// Index in `plan.actions`.
    pub index: usize,
    /// `goto`, `execute`, `cooperate` or `rescue`.
    pub kind: &'static str,
    /// The agents the action names.
    pub agents: Vec<String>,
}

impl ActionRef {
    /// The reference to `action`, number `index` of its plan.
    pub fn new(index: usize, action: &Action) -> Self {
        let kind = match action {
            Action::Goto { .. } => "goto",
            Action::Execute { .. } => "execute",
            Action::Cooperate { .. } => "cooperate",
            Action::Rescue { .. } => "rescue",
        };
        ActionRef {
            index,
            kind,
            agents: action.agents().to_vec(),
        }
    }
}

impl fmt::Display for ActionRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "action {} ({} by {})",
            self.index,
            self.kind,
            self.agents.join("+")
        )
    }
}

/// One rule of the spec's "Semantics" section that a plan breaks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Violation {
    /// Start or end is not a number, negative, or the end comes first.
    #[error("{at}: times must be finite with 0 <= start <= end")]
    BadTimes {
        /// The action.
        at: ActionRef,
    },
    /// The action starts before the one listed ahead of it.
    #[error("{at}: actions must be listed in order of start_s")]
    OutOfOrder {
        /// The action.
        at: ActionRef,
    },
    /// The action names an agent the scenario does not have.
    #[error("{at}: unknown agent \"{agent}\"")]
    UnknownAgent {
        /// The action.
        at: ActionRef,
        /// The id it names.
        agent: String,
    },
    /// The action names one agent twice.
    #[error("{at}: agent \"{agent}\" listed twice")]
    AgentListedTwice {
        /// The action.
        at: ActionRef,
        /// The agent.
        agent: String,
    },
    /// The action names no agent of the scenario.
    #[error("{at}: names no agent")]
    NoAgent {
        /// The action.
        at: ActionRef,
    },
    /// A disabled agent (`state.disabled`) acts.
    #[error("{at}: agent \"{agent}\" is disabled and cannot act")]
    AgentDisabled {
        /// The action.
        at: ActionRef,
        /// The agent.
        agent: String,
    },
    /// An astronaut in an emergency acts (thesis 3.3.1, safety preconditions).
    #[error("{at}: astronaut \"{astronaut}\" is in an emergency and cannot act")]
    AstronautInEmergency {
        /// The action.
        at: ActionRef,
        /// The astronaut.
        astronaut: String,
    },
    /// A rescuer acts after reaching the astronaut it stays with.
    #[error(
        "{at}: agent \"{agent}\" stays with the astronaut it rescued at {since_s:.3} s and takes no further action"
    )]
    RescuerStays {
        /// The action.
        at: ActionRef,
        /// The rescuer.
        agent: String,
        /// When it reached the astronaut, s.
        since_s: f64,
    },
    /// An agent starts before its previous action ends.
    #[error("{at}: agent \"{agent}\" is still busy until {until_s:.3} s")]
    AgentBusy {
        /// The action.
        at: ActionRef,
        /// The agent.
        agent: String,
        /// When its previous action ends, s.
        until_s: f64,
    },
    /// A goto names more than one agent.
    #[error("{at}: a goto moves exactly one agent")]
    GotoNotOneAgent {
        /// The action.
        at: ActionRef,
    },
    /// A rescue targets an agent the scenario does not have.
    #[error("{at}: unknown target \"{target}\"")]
    UnknownTarget {
        /// The action.
        at: ActionRef,
        /// The id it names.
        target: String,
    },
    /// A rescue targets an agent that asked for no help.
    #[error("{at}: \"{target}\" has no open help request")]
    NoHelpRequest {
        /// The action.
        at: ActionRef,
        /// The target.
        target: String,
    },
    /// The rescuer lacks life support or the competence asked for, or is not alone.
    #[error("{at}: \"{agent}\" cannot serve this help request")]
    CannotServe {
        /// The action.
        at: ActionRef,
        /// The (first) rescuer.
        agent: String,
    },
    /// A second rescue serves the same help request.
    #[error("{at}: the help request of \"{target}\" is already served")]
    AlreadyServed {
        /// The action.
        at: ActionRef,
        /// The astronaut who asked.
        target: String,
    },
    /// A traverse is shorter than the distance at the agent's speed allows.
    #[error(
        "{at}: traversing {distance_m:.3} m at {speed_mps:.3} m/s takes {need_s:.3} s, not {took_s:.3} s"
    )]
    TooFast {
        /// The action.
        at: ActionRef,
        /// Distance covered, m.
        distance_m: f64,
        /// The agent's speed, m/s.
        speed_mps: f64,
        /// Time the traverse needs, s.
        need_s: f64,
        /// Time the plan gives it, s.
        took_s: f64,
    },
    /// An emergency goes unserved though an agent could reach it (thesis 4.2.4).
    #[error(
        "the emergency of \"{astronaut}\" is not served by any rescue action, though \"{rescuer}\" could reach it"
    )]
    EmergencyNotServed {
        /// The astronaut in need.
        astronaut: String,
        /// An agent with life support and the energy to reach them.
        rescuer: String,
    },
    /// An agent spends more energy than it has.
    #[error("agent \"{agent}\" needs {needs:.3} energy but has {has:.3}")]
    EnergyExceeded {
        /// The agent.
        agent: String,
        /// Energy its actions take.
        needs: f64,
        /// Energy it has.
        has: f64,
    },
    /// An execute or cooperate names a task the scenario does not have.
    #[error("{at}: unknown task \"{task}\"")]
    UnknownTask {
        /// The action.
        at: ActionRef,
        /// The id it names.
        task: String,
    },
    /// An execute names more than one agent.
    #[error("{at}: an execute action has exactly one agent; use cooperate")]
    ExecuteNotOneAgent {
        /// The action.
        at: ActionRef,
    },
    /// A cooperate names a single agent.
    #[error("{at}: a cooperate action needs two or more agents; use execute")]
    CooperateTooFew {
        /// The action.
        at: ActionRef,
    },
    /// The task is in `state.done` already.
    #[error("{at}: task \"{task}\" is already done (state.done)")]
    TaskAlreadyDone {
        /// The action.
        at: ActionRef,
        /// The task.
        task: String,
    },
    /// The task is done by two actions.
    #[error("{at}: task \"{task}\" is done twice")]
    TaskDoneTwice {
        /// The action.
        at: ActionRef,
        /// The task.
        task: String,
    },
    /// The coalition does not cover the task's competences.
    #[error("{at}: the agents lack {} for task \"{task}\"", .missing.join(", "))]
    MissingCompetences {
        /// The action.
        at: ActionRef,
        /// The task.
        task: String,
        /// The competences nobody in the coalition holds.
        missing: Vec<String>,
    },
    /// The action is shorter than the task's duration.
    #[error("{at}: task \"{task}\" lasts {lasts_s:.3} s, not {took_s:.3} s")]
    TaskTooShort {
        /// The action.
        at: ActionRef,
        /// The task.
        task: String,
        /// The task's duration, s.
        lasts_s: f64,
        /// Time the plan gives it, s.
        took_s: f64,
    },
    /// A task of `after` is not done anywhere in the plan.
    #[error("{at}: task \"{task}\" needs \"{prerequisite}\" done before it starts")]
    PrerequisiteNotDone {
        /// The action.
        at: ActionRef,
        /// The task.
        task: String,
        /// The task it must follow.
        prerequisite: String,
    },
    /// The task starts before a task of its `after` ends.
    #[error(
        "{at}: task \"{task}\" starts at {start_s:.3} s before \"{prerequisite}\" ends at {prerequisite_end_s:.3} s"
    )]
    StartsBeforePrerequisite {
        /// The action.
        at: ActionRef,
        /// The task.
        task: String,
        /// Its start, s.
        start_s: f64,
        /// The task it must follow.
        prerequisite: String,
        /// When that task ends, s.
        prerequisite_end_s: f64,
    },
    /// A member of the coalition is elsewhere when the task starts.
    #[error("{at}: agent \"{agent}\" is not at the position of task \"{task}\"")]
    NotAtTask {
        /// The action.
        at: ActionRef,
        /// The agent.
        agent: String,
        /// The task.
        task: String,
    },
    /// The plan names another scenario than the one it is checked against.
    #[error(
        "the plan is for scenario \"{plan}\", not \"{scenario}\" - check it against the scenario it was made for"
    )]
    OtherScenario {
        /// The plan's `scenario`.
        plan: String,
        /// The scenario's `name`.
        scenario: String,
    },
    /// `unassigned` names a task the scenario does not have.
    #[error("unassigned names unknown task \"{task}\"")]
    UnassignedUnknownTask {
        /// The id it names.
        task: String,
    },
    /// `unassigned` names a task twice.
    #[error("unassigned lists task \"{task}\" twice")]
    UnassignedTwice {
        /// The task.
        task: String,
    },
    /// `unassigned` names a task in `state.done`, which is not to do.
    #[error("unassigned lists task \"{task}\", which is already done (state.done)")]
    UnassignedAlreadyDone {
        /// The task.
        task: String,
    },
    /// `unassigned` names a task an action of the plan does.
    #[error("unassigned lists task \"{task}\", which an action of the plan does")]
    UnassignedButPlanned {
        /// The task.
        task: String,
    },
    /// `tasks_done` differs from the tasks the actions do.
    #[error("tasks_done says {says} but the actions do {actual}")]
    TasksDoneMismatch {
        /// The plan's figure.
        says: usize,
        /// The replay's.
        actual: usize,
    },
    /// `value` differs from the worth of the tasks done.
    #[error("value says {says} but the tasks done are worth {actual}")]
    ValueMismatch {
        /// The plan's figure.
        says: f64,
        /// The replay's.
        actual: f64,
    },
    /// `makespan_s` differs from the end of the last action.
    #[error("makespan_s says {says} but the last action ends at {actual:.6}")]
    MakespanMismatch {
        /// The plan's figure, s.
        says: f64,
        /// The replay's, s.
        actual: f64,
    },
    /// `rescue_arrival_s` differs from the rescue actions.
    #[error("rescue_arrival_s says {says:?} but the rescue actions give {actual:?}")]
    RescueArrivalMismatch {
        /// The plan's figure, s.
        says: Option<f64>,
        /// The replay's, s.
        actual: Option<f64>,
    },
}

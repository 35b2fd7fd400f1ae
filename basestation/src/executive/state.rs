//! What the executive knows about each agent and task.

use std::collections::{BTreeSet, VecDeque};

use protocol::HelpType;
use serde::Serialize;

use crate::planner::plan::{Action, Plan};
use crate::planner::scenario::{AgentKind, AgentSpec};

/// One planned step of one agent, times in mission seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Step {
    /// What it is.
    pub kind: StepKind,
    /// Planned start, mission s.
    pub planned_start_s: f64,
    /// Planned end, mission s.
    pub planned_end_s: f64,
}

impl Step {
    /// A traverse (a Goto or a rescue), as opposed to a task.
    pub fn is_motion(&self) -> bool {
        !matches!(self.kind, StepKind::Task { .. })
    }
}

/// The kinds of step.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StepKind {
    /// Travel to a point.
    Goto {
        /// Goal, m.
        to: [f64; 2],
    },
    /// Do a task, alone or with a coalition.
    Task {
        /// Task index in the scenario (the task number on the link).
        task: usize,
        /// The coalition, this agent included.
        members: Vec<String>,
    },
    /// Go to an astronaut who asked for help.
    Rescue {
        /// The astronaut.
        target: String,
    },
}

/// A step under way.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Active {
    /// The step.
    pub step: Step,
    /// When it was sent, mission s.
    pub started_s: f64,
}

/// The link as the executive sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// Never registered.
    Absent,
    /// Registered and talking.
    Connected,
    /// The connection closed; not yet lost.
    Disconnected,
    /// Silent for longer than the agent timeout.
    Lost,
}

/// One agent.
#[derive(Debug, Clone)]
pub struct AgentState {
    /// The scenario's description.
    pub spec: AgentSpec,
    /// Link state.
    pub link: LinkState,
    /// Last message, wall s.
    pub last_heard_s: f64,
    /// Last reported position, m.
    pub pos: [f64; 2],
    /// Last reported heading, rad from +x, counter-clockwise.
    pub heading: f64,
    /// Last reported energy.
    pub energy: f64,
    /// Whether a first update has arrived.
    pub reported: bool,
    /// The help type of the last update (edge detection).
    pub last_help: Option<HelpType>,
    /// An open help request and when it was made (mission s).
    pub help_open: Option<(HelpType, f64)>,
    /// Why the astronaut's current tool request was refused, while it stands.
    pub help_refused: Option<String>,
    /// The astronaut left the plan.
    pub left: bool,
    /// Out of the plan for good: a rescued astronaut, or its rescuer staying with it.
    pub holding: bool,
    /// The step under way.
    pub current: Option<Active>,
    /// The steps to come.
    pub queue: VecDeque<Step>,
    /// Progress samples of the current traverse.
    pub progress: super::lateness::ProgressWindow,
    /// Current predicted delay against the plan, mission s.
    pub delay_s: f64,
    /// Mission time of the last lateness re-plan caused by this agent.
    pub late_replan_at_s: f64,
    /// Where it stood when it was found stalled and planned around; it is planned in
    /// again once it moves away from there.
    pub stalled_at: Option<[f64; 2]>,
    /// Goal of a Goto taken back while under way: an arrival report for it may
    /// still be on the link and must not end the Goto sent since.
    pub superseded_goal: Option<[f64; 2]>,
    /// Last whole image received.
    pub last_image: Option<super::approval::StoredImage>,
    /// Outbound link, when connected.
    pub conn: Option<u64>,
}

impl AgentState {
    /// A fresh agent from its scenario entry.
    pub fn new(spec: AgentSpec, window_s: f64) -> Self {
        Self {
            pos: spec.position,
            heading: 0.0,
            energy: spec.energy,
            spec,
            link: LinkState::Absent,
            last_heard_s: 0.0,
            reported: false,
            last_help: None,
            help_open: None,
            help_refused: None,
            left: false,
            holding: false,
            current: None,
            queue: VecDeque::new(),
            progress: super::lateness::ProgressWindow::new(window_s),
            delay_s: 0.0,
            late_replan_at_s: f64::NEG_INFINITY,
            stalled_at: None,
            superseded_goal: None,
            last_image: None,
            conn: None,
        }
    }

    /// Whether the agent can be given work.
    pub fn available(&self) -> bool {
        matches!(self.link, LinkState::Connected | LinkState::Disconnected)
            && !self.left
            && !self.holding
            && !self.in_emergency()
            && self.stalled_at.is_none()
    }

    /// Whether this astronaut has an open emergency.
    pub fn in_emergency(&self) -> bool {
        matches!(self.help_open, Some((HelpType::Emergency, _)))
    }

    /// Whether it is an astronaut.
    pub fn is_astronaut(&self) -> bool {
        self.spec.kind == AgentKind::Astronaut
    }

    /// Straight-line travel time to `to`, mission s.
    pub fn travel_s(&self, to: [f64; 2]) -> f64 {
        distance(self.pos, to) / self.spec.speed.max(1e-6)
    }
}

/// Where a task stands.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum TaskStatus {
    /// Not done yet.
    Pending,
    /// Under way with these members; `reported` have finished it.
    Running {
        /// The coalition.
        members: Vec<String>,
        /// Members that reported success.
        reported: BTreeSet<String>,
    },
    /// Done, waiting for an astronaut's yes/no.
    AwaitingApproval {
        /// Who was asked.
        astronaut: String,
    },
    /// Done.
    Done,
    /// Failed more often than the retry policy allows.
    Abandoned,
}

/// One task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskState {
    /// Task id.
    pub id: String,
    /// Status.
    pub status: TaskStatus,
    /// Failures so far.
    pub failures: u32,
    /// Planned end in the latest plan, mission s.
    pub planned_end_s: Option<f64>,
    /// Actual end, mission s.
    pub actual_end_s: Option<f64>,
}

/// Euclidean distance, m.
pub fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Splits a plan into each agent's steps, times shifted by `origin_s`.
pub fn steps_of(
    plan: &Plan,
    agent: &str,
    origin_s: f64,
    task_index: impl Fn(&str) -> Option<usize>,
) -> VecDeque<Step> {
    let mut out = VecDeque::new();
    for action in plan
        .actions
        .iter()
        .filter(|a| a.agents().iter().any(|x| x == agent))
    {
        let kind = match action {
            Action::Goto { to, .. } => StepKind::Goto { to: *to },
            Action::Execute { task, agents, .. } | Action::Cooperate { task, agents, .. } => {
                let Some(task) = task_index(task) else {
                    continue;
                };
                StepKind::Task {
                    task,
                    members: agents.clone(),
                }
            }
            Action::Rescue { target, .. } => StepKind::Rescue {
                target: target.clone(),
            },
        };
        out.push_back(Step {
            kind,
            planned_start_s: origin_s + action.start_s(),
            planned_end_s: origin_s + action.end_s(),
        });
    }
    out
}

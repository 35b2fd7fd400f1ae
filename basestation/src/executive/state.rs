//! What the executive knows about each agent and task.

use std::collections::{BTreeSet, VecDeque};

use protocol::HelpType;
use serde::Serialize;

use crate::ids::{AgentId, TaskId};
use crate::planner::plan::{Action, Plan};
use crate::planner::scenario::{AgentKind, AgentSpec};

/// One planned step of one agent, times in mission seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Step {
    /// What the agent does in it: travel, a task, or a rescue.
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
        members: Vec<AgentId>,
    },
    /// Go to an astronaut who asked for help.
    Rescue {
        /// The astronaut asking, whose reported position is the goal.
        target: AgentId,
    },
}

/// A step under way.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Active {
    /// The step as planned (its times those of the plan it came from).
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
    /// The agent's name on the link and in the log (the scenario's `id`).
    pub id: AgentId,
    /// The scenario's description: kind, competences, speed, energy.
    pub spec: AgentSpec,
    /// Whether its link is up, dropped for a moment, or lost.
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
    /// An open help request and when it was made (mission s).
    pub help_open: Option<(HelpType, f64)>,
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
    /// Where it stood when it was found stalled and planned around; it is planned in
    /// again once it moves away from there.
    pub stalled_at: Option<[f64; 2]>,
    /// Goal of a Goto taken back while under way: an arrival report for it may
    /// still be on the link and must not end the Goto sent since.
    pub superseded_goal: Option<[f64; 2]>,
    /// Outbound link, when connected.
    pub conn: Option<u64>,
}

impl AgentState {
    /// A fresh agent from its scenario entry.
    pub fn new(spec: AgentSpec, window_s: f64) -> Self {
        Self {
            id: AgentId::from(&spec.id),
            pos: spec.position,
            heading: 0.0,
            energy: spec.energy,
            spec,
            link: LinkState::Absent,
            last_heard_s: 0.0,
            reported: false,
            help_open: None,
            left: false,
            holding: false,
            current: None,
            queue: VecDeque::new(),
            progress: super::lateness::ProgressWindow::new(window_s),
            delay_s: 0.0,
            stalled_at: None,
            superseded_goal: None,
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
        /// The coalition doing it.
        members: Vec<AgentId>,
        /// Members that reported success.
        reported: BTreeSet<AgentId>,
    },
    /// Done, waiting for an astronaut's yes/no.
    AwaitingApproval {
        /// The astronaut asked; only its answer counts.
        astronaut: AgentId,
    },
    /// Done.
    Done,
    /// Failed more often than the retry policy allows.
    Abandoned,
}

/// One task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskState {
    /// The task's name in the scenario; its index there is its number on the link.
    pub id: TaskId,
    /// Where it stands: pending, under way, awaiting approval, done or abandoned.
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

/// Splits a plan into `agent`'s steps, times shifted by `origin_s`; `task_index` maps
/// a task's name to its index in the scenario.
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
                    members: agents.iter().map(AgentId::from).collect(),
                }
            }
            Action::Rescue { target, .. } => StepKind::Rescue {
                target: AgentId::from(target),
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

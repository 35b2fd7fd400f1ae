//! The live state the UI shows: positions, plan, schedule and energy planned against
//! actual, recent events.

use serde::Serialize;

use super::approval::Approval;
use super::core::Executive;
use super::event::TimedEvent;
use super::state::{LinkState, Step, TaskState};
use crate::ids::AgentId;
use crate::planner::plan::Plan;

/// One agent as the UI shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentView {
    /// The agent's name on the link and in the scenario.
    pub id: AgentId,
    /// Whether its link is up, dropped for a moment, or lost.
    pub link: LinkState,
    /// Last reported position, m.
    pub position: [f64; 2],
    /// Last reported heading, rad from +x, counter-clockwise.
    pub heading: f64,
    /// Reported energy.
    pub energy: f64,
    /// Energy the plan expects it to have left at its end.
    pub energy_planned_end: Option<f64>,
    /// The step under way and when it started (mission s).
    pub current: Option<(Step, f64)>,
    /// Steps to come, with planned times moved by the delays predicted now.
    pub queue: Vec<Step>,
    /// Predicted delay of the step under way, mission s; later steps shift by it.
    pub delay_s: f64,
    /// Open help request, if any: `emergency` or the competence asked for.
    pub help: Option<String>,
    /// Why the astronaut's tool request was refused, while it stands.
    pub help_refused: Option<String>,
    /// Left the plan.
    pub left: bool,
    /// Out of the plan with a rescuer.
    pub holding: bool,
}

/// Everything the UI needs at one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// The mission time the snapshot was taken at, s.
    pub mission_s: f64,
    /// Planning under way.
    pub planning: bool,
    /// The mission is over.
    pub finished: bool,
    /// Every agent of the scenario, in its order.
    pub agents: Vec<AgentView>,
    /// Tasks with planned and actual ends.
    pub tasks: Vec<TaskState>,
    /// The plan applied last.
    pub plan: Option<Plan>,
    /// Results waiting for an astronaut's yes/no, with their images.
    pub approvals: Vec<Approval>,
    /// The most recent events.
    pub events: Vec<TimedEvent>,
}

impl Executive {
    /// The state now.
    pub fn snapshot(&self) -> Snapshot {
        let shifts = self.step_shifts();
        let agents = self
            .agents
            .iter()
            .enumerate()
            .map(|(k, a)| {
                // From where and with what energy the plan found the agent.
                let basis = self.dispatch.planned_agent(&a.spec.id).unwrap_or(&a.spec);
                let planned_end = self.dispatch.plan().map(|p| {
                    basis.energy - crate::executive::energy::planned_use(&self.scenario, p, basis)
                });
                AgentView {
                    id: a.id.clone(),
                    link: a.link,
                    position: a.pos,
                    heading: a.heading,
                    energy: a.energy,
                    energy_planned_end: planned_end,
                    current: a.current.as_ref().map(|c| (c.step.clone(), c.started_s)),
                    queue: a
                        .queue
                        .iter()
                        .zip(shifts.get(k).into_iter().flatten())
                        .map(|(st, sh)| Step {
                            planned_start_s: st.planned_start_s + sh,
                            planned_end_s: st.planned_end_s + sh,
                            ..st.clone()
                        })
                        .collect(),
                    delay_s: a.delay_s,
                    help: a.help_open.as_ref().map(|(h, _)| match h {
                        protocol::HelpType::Emergency => "emergency".to_string(),
                        protocol::HelpType::Competence(c) => c.to_string(),
                    }),
                    help_refused: self.contingencies.refusal(k).map(str::to_string),
                    left: a.left,
                    holding: a.holding,
                }
            })
            .collect();
        Snapshot {
            mission_s: self.mission_s(),
            planning: self.dispatch.is_planning(),
            finished: self.finished,
            agents,
            tasks: self.tasks.clone(),
            plan: self.dispatch.plan().cloned(),
            approvals: self.pending_approvals(),
            events: self.recent.iter().cloned().collect(),
        }
    }
}

//! The JSON of `GET /api/snapshot` and of the WebSocket's `snapshot` messages: the
//! executive's snapshot joined with the scenario (where tasks are, what agents are)
//! and the [`History`] (paths driven, finished steps, energy over time), so one
//! document draws the map, the Gantt chart and the energy chart.

use serde::Serialize;

use super::history::{History, StepRecord};
use crate::executive::Snapshot;
use crate::executive::snapshot::AgentView;
use crate::executive::state::{LinkState, StepKind, TaskStatus};
use crate::ids::AgentId;
use crate::planner::plan::Plan;
use crate::planner::scenario::{AgentKind, AgentSpec, Scenario, TaskSpec};

/// Everything the pages draw at one instant.
#[derive(Debug, Clone, Serialize)]
pub struct MissionView {
    /// Scenario name.
    pub scenario: String,
    /// The mission time the view shows, s.
    pub mission_s: f64,
    /// Mission clock rate against the wall clock.
    pub speedup: f64,
    /// Planning under way.
    pub planning: bool,
    /// The mission is over.
    pub finished: bool,
    /// Competences some rover has: what an astronaut can ask a rover to bring.
    pub tools: Vec<String>,
    /// Every agent of the scenario.
    pub agents: Vec<AgentOut>,
    /// Every task of the scenario.
    pub tasks: Vec<TaskOut>,
    /// The plan applied last (times from its own start).
    pub plan: Option<Plan>,
    /// Each agent's steps, planned and actual, mission s.
    pub schedule: Vec<ScheduleRow>,
    /// Each agent's energy, planned and reported.
    pub energy: Vec<EnergyRow>,
    /// Results waiting for an astronaut's yes/no.
    pub approvals: Vec<ApprovalOut>,
    /// The most recent events.
    pub events: Vec<crate::executive::TimedEvent>,
}

/// One agent.
#[derive(Debug, Clone, Serialize)]
pub struct AgentOut {
    /// The agent's name in the scenario and on the link.
    pub id: String,
    /// `rover` or `astronaut`.
    pub kind: AgentKind,
    /// What it is doing, in one word (see [`agent_state`]).
    pub state: &'static str,
    /// The link as the executive sees it.
    pub link: LinkState,
    /// Last reported position, m.
    pub position: [f64; 2],
    /// Last reported heading, rad from +x.
    pub heading: f64,
    /// Reported energy.
    pub energy: f64,
    /// Energy at the mission's start.
    pub energy_start: f64,
    /// Energy the plan expects it to have at its end.
    pub energy_planned_end: Option<f64>,
    /// Predicted delay of the step under way, s.
    pub delay_s: f64,
    /// Open help request: `emergency` or a competence.
    pub help: Option<String>,
    /// Left the plan.
    pub left: bool,
    /// Out of the plan with a rescuer.
    pub holding: bool,
    /// Competences.
    pub competences: Vec<String>,
    /// Carries life support.
    pub life_support: bool,
    /// The step under way.
    pub current: Option<ScheduleStep>,
    /// Steps to come.
    pub queue: Vec<ScheduleStep>,
    /// The path driven, `[x, y]` m, oldest first (bounded).
    pub trail: Vec<[f64; 2]>,
}

/// One task.
#[derive(Debug, Clone, Serialize)]
pub struct TaskOut {
    /// The task's name in the scenario.
    pub id: String,
    /// Task type, e.g. `ROCK_SAMPLING`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Where, m.
    pub position: [f64; 2],
    /// Competences it needs.
    pub competences: Vec<String>,
    /// Its result needs an astronaut's yes/no.
    pub approval: bool,
    /// Expected duration, s.
    pub duration_s: f64,
    /// Where it stands.
    #[serde(flatten)]
    pub status: TaskStatus,
    /// Failures so far.
    pub failures: u32,
    /// Planned end, mission s.
    pub planned_end_s: Option<f64>,
    /// Actual end, mission s.
    pub actual_end_s: Option<f64>,
}

/// One step of an agent's schedule.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduleStep {
    /// The step and its times.
    #[serde(flatten)]
    pub record: StepRecord,
    /// For people: `goto (x, y)`, `t3 WATER_TEST with rover2`, `rescue astronaut0`.
    pub label: String,
    /// Task id of a task step.
    pub task_id: Option<String>,
}

/// One agent's row of the Gantt chart: finished steps, the one under way, and those
/// to come.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduleRow {
    /// The agent whose row it is.
    pub agent: String,
    /// Steps in time order.
    pub steps: Vec<ScheduleStep>,
}

/// One agent's energy curves (thesis Figure 4.6).
#[derive(Debug, Clone, Serialize)]
pub struct EnergyRow {
    /// The agent whose curves they are.
    pub agent: String,
    /// Expected energy over mission time, from the agent's and tasks' definitions
    /// (`[s, energy]` points).
    pub planned: Vec<[f64; 2]>,
    /// Reported energy over mission time.
    pub actual: Vec<[f64; 2]>,
}

/// A result waiting for an answer.
#[derive(Debug, Clone, Serialize)]
pub struct ApprovalOut {
    /// The task whose result waits for approval.
    pub task: String,
    /// Task type.
    #[serde(rename = "type")]
    pub kind: String,
    /// The astronaut asked.
    pub astronaut: String,
    /// Whose result it is.
    pub image_from: Option<String>,
    /// Image size, bytes (0: none).
    pub image_len: usize,
    /// Where the picture is served, when there is one.
    pub image_url: Option<String>,
}

/// What an agent is doing, in one word: `absent`, `lost`, `disconnected`, `holding`
/// (with its rescuer), `left` (the plan), `emergency`, `needs_tool`, `moving`,
/// `working`, `rescuing` or `idle`.
pub fn agent_state(a: &AgentView) -> &'static str {
    match a.link {
        LinkState::Absent => return "absent",
        LinkState::Lost => return "lost",
        LinkState::Disconnected => return "disconnected",
        LinkState::Connected => {}
    }
    if a.holding {
        return "holding";
    }
    if a.left {
        return "left";
    }
    match a.help.as_deref() {
        Some("emergency") => return "emergency",
        Some(_) => return "needs_tool",
        None => {}
    }
    match a.current.as_ref().map(|(s, _)| &s.kind) {
        Some(StepKind::Goto { .. }) => "moving",
        Some(StepKind::Task { .. }) => "working",
        Some(StepKind::Rescue { .. }) => "rescuing",
        None => "idle",
    }
}

/// Competences some rover has, sorted, each once.
pub fn rover_tools(scenario: &Scenario) -> Vec<String> {
    let mut tools: Vec<String> = scenario
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Rover)
        .flat_map(|a| a.competences.iter().cloned())
        .collect();
    tools.sort_unstable();
    tools.dedup();
    tools
}

/// Rounds to centimetres (or hundredths), so the pages get short numbers.
fn r2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn label(kind: &StepKind, tasks: &[TaskSpec], me: &str) -> (String, Option<String>) {
    match kind {
        StepKind::Goto { to } => (format!("goto ({:.1}, {:.1})", to[0], to[1]), None),
        StepKind::Rescue { target } => (format!("rescue {target}"), None),
        StepKind::Task { task, members } => {
            let (id, ty) = tasks
                .get(*task)
                .map_or(("?", "?"), |t| (t.id.as_str(), t.kind.as_str()));
            let others: Vec<&str> = members
                .iter()
                .map(AgentId::as_str)
                .filter(|m| *m != me)
                .collect();
            let with = if others.is_empty() {
                String::new()
            } else {
                format!(" with {}", others.join(", "))
            };
            (format!("{id} {ty}{with}"), Some(id.to_string()))
        }
    }
}

fn step_out(record: StepRecord, tasks: &[TaskSpec], me: &str) -> ScheduleStep {
    let (label, task_id) = label(&record.kind, tasks, me);
    ScheduleStep {
        record,
        label,
        task_id,
    }
}

/// Expected energy over time along `steps` (thesis Figure 4.6, the green curve): a
/// traverse costs its length times the energy per metre, a task its energy, a rescue
/// its duration at the agent's speed (`spec/planning.md`, "Semantics"). A step that a
/// re-plan cut short (the next one starts before its planned end) is charged for the
/// part of it planned before the cut, so the curve follows the plan as it stood.
pub fn planned_energy(spec: &AgentSpec, tasks: &[TaskSpec], steps: &[StepRecord]) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(2 * steps.len() + 1);
    let mut e = spec.energy;
    let mut at = spec.position;
    out.push([steps.first().map_or(0.0, |s| s.planned_start_s), e]);
    for (i, s) in steps.iter().enumerate() {
        let (start, full_end) = (s.planned_start_s, s.planned_end_s);
        let end = steps
            .get(i + 1)
            .map_or(full_end, |n| full_end.min(n.planned_start_s.max(start)));
        let part = if full_end > start {
            ((end - start) / (full_end - start)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let cost = match &s.kind {
            StepKind::Goto { to } => {
                let d = (to[0] - at[0]).hypot(to[1] - at[1]);
                at = [
                    at[0] + (to[0] - at[0]) * part,
                    at[1] + (to[1] - at[1]) * part,
                ];
                d * spec.energy_per_meter
            }
            StepKind::Task { task, .. } => tasks.get(*task).map_or(0.0, |t| t.energy),
            StepKind::Rescue { .. } => {
                (full_end - start).max(0.0) * spec.speed * spec.energy_per_meter
            }
        };
        out.push([r2(start), r2(e)]);
        e -= cost * part;
        out.push([r2(end), r2(e)]);
    }
    out
}

/// The view of `snap` for `scenario`, with `history`.
pub fn mission_view(
    snap: &Snapshot,
    scenario: &Scenario,
    history: &History,
    speedup: f64,
) -> MissionView {
    let tasks = &scenario.tasks;
    let mut agents = Vec::with_capacity(snap.agents.len());
    let mut schedule = Vec::with_capacity(snap.agents.len());
    let mut energy = Vec::with_capacity(snap.agents.len());
    for view in &snap.agents {
        let Some(spec) = scenario.agents.iter().find(|a| a.id == view.id) else {
            continue;
        };
        let past = history.agent(view.id.as_str());
        let current = view.current.as_ref().map(|(step, started_s)| {
            // The history's record keeps the actual start of a step a re-plan kept.
            let actual = past
                .and_then(|p| p.current.as_ref())
                .filter(|c| c.kind == step.kind)
                .and_then(|c| c.actual_start_s)
                .unwrap_or(*started_s);
            StepRecord {
                actual_start_s: Some(actual),
                ..StepRecord::planned(step)
            }
        });
        let queue: Vec<StepRecord> = view.queue.iter().map(StepRecord::planned).collect();
        let mut steps: Vec<StepRecord> = past
            .map(|p| p.done.iter().cloned().collect())
            .unwrap_or_default();
        steps.extend(current.iter().cloned());
        steps.extend(queue.iter().cloned());
        energy.push(EnergyRow {
            agent: view.id.to_string(),
            planned: planned_energy(spec, tasks, &steps),
            actual: past.map_or_else(Vec::new, |p| {
                p.energy
                    .points()
                    .iter()
                    .map(|&[t, e]| [r2(t), r2(e)])
                    .collect()
            }),
        });
        schedule.push(ScheduleRow {
            agent: view.id.to_string(),
            steps: steps
                .into_iter()
                .map(|r| step_out(r, tasks, view.id.as_str()))
                .collect(),
        });
        agents.push(AgentOut {
            id: view.id.to_string(),
            kind: spec.kind,
            state: agent_state(view),
            link: view.link,
            position: [r2(view.position[0]), r2(view.position[1])],
            heading: (view.heading * 1000.0).round() / 1000.0,
            energy: r2(view.energy),
            energy_start: spec.energy,
            energy_planned_end: view.energy_planned_end.map(r2),
            delay_s: r2(view.delay_s),
            help: view.help.clone(),
            left: view.left,
            holding: view.holding,
            competences: spec.competences.clone(),
            life_support: spec.life_support,
            current: current.map(|r| step_out(r, tasks, view.id.as_str())),
            queue: queue
                .into_iter()
                .map(|r| step_out(r, tasks, view.id.as_str()))
                .collect(),
            trail: past.map_or_else(Vec::new, |p| {
                p.trail
                    .poses()
                    .iter()
                    .map(|p| [r2(p[0]), r2(p[1])])
                    .collect()
            }),
        });
    }
    let tasks_out = snap
        .tasks
        .iter()
        .zip(tasks)
        .map(|(state, spec)| TaskOut {
            id: state.id.to_string(),
            kind: spec.kind.clone(),
            position: spec.position,
            competences: spec.competences.clone(),
            approval: spec.approval,
            duration_s: spec.duration,
            status: state.status.clone(),
            failures: state.failures,
            planned_end_s: state.planned_end_s,
            actual_end_s: state.actual_end_s,
        })
        .collect();
    let approvals = snap
        .approvals
        .iter()
        .map(|a| ApprovalOut {
            task: a.task.to_string(),
            kind: tasks
                .iter()
                .find(|t| t.id == a.task)
                .map_or_else(String::new, |t| t.kind.clone()),
            astronaut: a.astronaut.to_string(),
            image_from: a.image_from.as_ref().map(AgentId::to_string),
            image_len: a.image_len,
            image_url: (a.image_len > 0).then(|| format!("/api/approvals/{}/image", a.task)),
        })
        .collect();
    MissionView {
        scenario: scenario.name.clone(),
        mission_s: r2(snap.mission_s),
        speedup,
        planning: snap.planning,
        finished: snap.finished,
        tools: rover_tools(scenario),
        agents,
        tasks: tasks_out,
        plan: snap.plan.clone(),
        schedule,
        energy,
        approvals,
        events: snap.events.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::executive::state::Step;

    fn spec() -> AgentSpec {
        AgentSpec {
            id: "rover1".into(),
            kind: AgentKind::Rover,
            position: [0.0, 0.0],
            speed: 2.0,
            energy: 100.0,
            energy_per_meter: 1.5,
            competences: vec!["DRILLING".into()],
            life_support: true,
        }
    }

    fn task() -> TaskSpec {
        TaskSpec {
            id: "t0".into(),
            kind: "DRILL_ROCK".into(),
            position: [3.0, 4.0],
            competences: vec!["DRILLING".into()],
            duration: 7.0,
            energy: 8.0,
            after: vec![],
            approval: false,
            value: 1.0,
        }
    }

    fn step(kind: StepKind, a: f64, b: f64) -> StepRecord {
        StepRecord::planned(&Step {
            kind,
            planned_start_s: a,
            planned_end_s: b,
        })
    }

    #[test]
    fn planned_energy_charges_distance_tasks_and_rescues_as_the_spec_says() {
        let steps = [
            step(StepKind::Goto { to: [3.0, 4.0] }, 0.0, 2.5),
            step(
                StepKind::Task {
                    task: 0,
                    members: vec!["rover1".into()],
                },
                2.5,
                9.5,
            ),
            step(
                StepKind::Rescue {
                    target: "astronaut0".into(),
                },
                9.5,
                11.5,
            ),
        ];
        let curve = planned_energy(&spec(), &[task()], &steps);
        // 5 m at 1.5 per metre, then the task's 8, then 2 s at 2 m/s at 1.5 per metre.
        assert_eq!(curve.first(), Some(&[0.0, 100.0]));
        assert_eq!(curve[2], [2.5, 92.5]);
        assert_eq!(curve[4], [9.5, 84.5]);
        assert_eq!(curve.last(), Some(&[11.5, 78.5]));
    }

    #[test]
    fn a_step_cut_short_by_a_re_plan_is_charged_up_to_the_cut() {
        // A 10 m traverse planned over 0-10 s, replaced at 4 s by one back home.
        let steps = [
            step(StepKind::Goto { to: [10.0, 0.0] }, 0.0, 10.0),
            step(StepKind::Goto { to: [0.0, 0.0] }, 4.0, 8.0),
        ];
        let curve = planned_energy(&spec(), &[], &steps);
        // 4 m at 1.5 per metre up to the cut, then 4 m back.
        assert_eq!(curve[2], [4.0, 94.0]);
        assert_eq!(curve.last(), Some(&[8.0, 88.0]));
    }

    #[test]
    fn only_rover_competences_are_tools_an_astronaut_can_ask_for() {
        let mut s = crate::planner::builtin::scenario("thesis-base").expect("built-in");
        let tools = rover_tools(&s);
        assert!(tools.contains(&"DRILLING".to_string()));
        assert!(
            !tools.contains(&"GRABBING".to_string()),
            "only the astronaut grabs"
        );
        s.agents.retain(|a| a.kind == AgentKind::Astronaut);
        assert!(rover_tools(&s).is_empty());
    }

    #[test]
    fn a_task_step_is_labelled_with_its_id_type_and_partners() {
        let kind = StepKind::Task {
            task: 0,
            members: vec!["rover1".into(), "astronaut0".into()],
        };
        let (text, id) = label(&kind, &[task()], "rover1");
        assert_eq!(text, "t0 DRILL_ROCK with astronaut0");
        assert_eq!(id.as_deref(), Some("t0"));
    }
}

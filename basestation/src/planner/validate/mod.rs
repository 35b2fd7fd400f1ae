//! `check-plan`: validates any plan against the model, independently of the search.
//!
//! It replays the actions per agent and checks every rule of the spec's "Semantics"
//! section, so a plan made by hand or by another tool is judged the same way. Each
//! broken rule is one [`Violation`].

mod violation;

use std::collections::HashMap;

pub use violation::{ActionRef, Violation};

use super::model::{Model, Need, Point};
use super::plan::{Action, Plan, Score};

/// Slack for times in the output, which are rounded to microseconds.
const TIME_TOL: f64 = 1e-5;
/// Slack for energy sums.
const ENERGY_TOL: f64 = 1e-6;
/// Slack between an agent's position and the task it works on, m.
const POSITION_TOL: f64 = 1e-6;
/// Slack on the plan's stated value.
const VALUE_TOL: f64 = 1e-6;
/// Slack on the plan's stated makespan and rescue arrival, s.
const SUMMARY_TIME_TOL: f64 = 1e-3;

/// Checks `plan` against `model`; its score, or every rule it breaks in plan order.
pub fn check_plan(model: &Model, plan: &Plan) -> Result<Score, Vec<Violation>> {
    let mut replay = Replay::new(model);
    if plan.scenario != model.name {
        // Task and agent ids repeat across scenarios (t1, rover1): a plan for another
        // one could otherwise pass, judged against the wrong positions and state.
        replay.broke(Violation::OtherScenario {
            plan: plan.scenario.clone(),
            scenario: model.name.clone(),
        });
    }
    for (n, action) in plan.actions.iter().enumerate() {
        replay.action(n, action);
    }
    replay.finish(plan)
}

/// One agent as the replay has it so far.
#[derive(Debug, Clone)]
struct AgentReplay {
    pos: Point,
    busy_until: f64,
    used: f64,
    /// When it reached the astronaut it rescued and now stays with.
    stopped_at: Option<f64>,
}

/// The action under replay: where it sits in the plan, its times, its agents' indices.
struct Step {
    at: ActionRef,
    start: f64,
    end: f64,
    agents: Vec<usize>,
}

/// The plan replayed action by action, collecting every rule it breaks.
struct Replay<'m> {
    model: &'m Model,
    agents: Vec<AgentReplay>,
    /// End of every task done so far, by task index.
    task_end: HashMap<usize, f64>,
    rescue_arrival: Option<f64>,
    /// Per help request of the model, whether a rescue serves it.
    served: Vec<bool>,
    /// Agents already on an emergency: one rescuer stays with one astronaut.
    rescuers: Vec<usize>,
    /// Astronauts in an emergency, who cannot act.
    in_emergency: Vec<usize>,
    prev_start: f64,
    makespan: f64,
    violations: Vec<Violation>,
}

impl<'m> Replay<'m> {
    /// Every agent at its start, idle, nothing spent and nothing done.
    fn new(model: &'m Model) -> Self {
        Replay {
            model,
            agents: model
                .agents
                .iter()
                .map(|a| AgentReplay {
                    pos: a.start,
                    busy_until: 0.0,
                    used: 0.0,
                    stopped_at: None,
                })
                .collect(),
            task_end: HashMap::new(),
            rescue_arrival: None,
            served: vec![false; model.help.len()],
            rescuers: Vec::new(),
            in_emergency: model
                .help
                .iter()
                .filter(|h| h.need == Need::Emergency)
                .map(|h| h.astronaut)
                .collect(),
            prev_start: f64::NEG_INFINITY,
            makespan: 0.0,
            violations: Vec::new(),
        }
    }

    /// Notes one broken rule.
    fn broke(&mut self, v: Violation) {
        self.violations.push(v);
    }

    /// Replays action number `n`.
    fn action(&mut self, n: usize, action: &Action) {
        let at = ActionRef::new(n, action);
        let (start, end) = (action.start_s(), action.end_s());
        if !(start.is_finite() && end.is_finite() && start >= -TIME_TOL && end >= start - TIME_TOL)
        {
            self.broke(Violation::BadTimes { at });
            return;
        }
        if start < self.prev_start - TIME_TOL {
            self.broke(Violation::OutOfOrder { at: at.clone() });
        }
        self.prev_start = self.prev_start.max(start);
        self.makespan = self.makespan.max(end);
        let Some(agents) = self.agent_indices(&at) else {
            return;
        };
        let step = Step {
            at,
            start,
            end,
            agents,
        };
        self.check_agents_free(&step);
        match action {
            Action::Goto { to, .. } => {
                if step.agents.len() != 1 {
                    self.broke(Violation::GotoNotOneAgent {
                        at: step.at.clone(),
                    });
                }
                self.travel(&step, step.agents[0], Point::from(*to));
            }
            Action::Rescue { target, .. } => self.rescue(&step, target),
            Action::Execute { task, .. } => self.task(&step, task, false),
            Action::Cooperate { task, .. } => self.task(&step, task, true),
        }
    }

    /// The model indices of the action's agents; `None` when one is unknown or listed
    /// twice, or there is none, after noting why.
    fn agent_indices(&mut self, at: &ActionRef) -> Option<Vec<usize>> {
        let mut ix = Vec::new();
        for id in &at.agents {
            match self.model.agent_index(id) {
                None => self.broke(Violation::UnknownAgent {
                    at: at.clone(),
                    agent: id.clone(),
                }),
                Some(i) if ix.contains(&i) => self.broke(Violation::AgentListedTwice {
                    at: at.clone(),
                    agent: id.clone(),
                }),
                Some(i) => ix.push(i),
            }
        }
        if ix.is_empty() {
            self.broke(Violation::NoAgent { at: at.clone() });
            return None;
        }
        (ix.len() == at.agents.len()).then_some(ix)
    }

    /// Every agent of the step may act and is free at its start.
    fn check_agents_free(&mut self, step: &Step) {
        for &i in &step.agents {
            let a = &self.model.agents[i];
            let r = &self.agents[i];
            let at = || step.at.clone();
            let mut found = Vec::new();
            if a.disabled {
                found.push(Violation::AgentDisabled {
                    at: at(),
                    agent: a.id.clone(),
                });
            }
            if self.in_emergency.contains(&i) {
                found.push(Violation::AstronautInEmergency {
                    at: at(),
                    astronaut: a.id.clone(),
                });
            }
            if let Some(t) = r.stopped_at {
                found.push(Violation::RescuerStays {
                    at: at(),
                    agent: a.id.clone(),
                    since_s: t,
                });
            }
            if step.start < r.busy_until - TIME_TOL {
                found.push(Violation::AgentBusy {
                    at: at(),
                    agent: a.id.clone(),
                    until_s: r.busy_until,
                });
            }
            self.violations.extend(found);
        }
    }

    /// A rescue of `target` by the step's first agent.
    fn rescue(&mut self, step: &Step, target: &str) {
        let model = self.model;
        let at = || step.at.clone();
        let i = step.agents[0];
        let Some(t) = model.agent_index(target) else {
            self.broke(Violation::UnknownTarget {
                at: at(),
                target: target.to_string(),
            });
            return;
        };
        let Some(h) = model.help.iter().position(|h| h.astronaut == t) else {
            self.broke(Violation::NoHelpRequest {
                at: at(),
                target: target.to_string(),
            });
            return;
        };
        let helper = &model.agents[i];
        let need = model.help[h].need;
        let able = match need {
            Need::Emergency => helper.life_support,
            Need::Competence(c) => helper.competences & c == c,
        };
        if !able || step.agents.len() != 1 {
            self.broke(Violation::CannotServe {
                at: at(),
                agent: helper.id.clone(),
            });
        }
        if self.served[h] {
            self.broke(Violation::AlreadyServed {
                at: at(),
                target: target.to_string(),
            });
        }
        self.served[h] = true;
        if need == Need::Emergency {
            self.rescuers.push(i);
        }
        self.travel(step, i, self.agents[t].pos);
        if need == Need::Emergency {
            self.agents[i].stopped_at = Some(step.end);
            self.rescue_arrival = Some(self.rescue_arrival.map_or(step.end, |r| r.min(step.end)));
        }
    }

    /// Agent `i` traverses to `dest` within the step's times.
    fn travel(&mut self, step: &Step, i: usize, dest: Point) {
        let model = self.model;
        let agent = &model.agents[i];
        let r = &mut self.agents[i];
        let d = r.pos.distance(dest);
        let need = agent.travel_s(d);
        let took = step.end - step.start;
        r.used += agent.travel_energy(d);
        r.pos = dest;
        r.busy_until = step.end;
        if took < need - TIME_TOL {
            self.broke(Violation::TooFast {
                at: step.at.clone(),
                distance_m: d,
                speed_mps: agent.speed_mps,
                need_s: need,
                took_s: took,
            });
        }
    }

    /// Task `task_id` done by the step's agents; `cooperate` says which action kind.
    fn task(&mut self, step: &Step, task_id: &str, cooperate: bool) {
        let Some(t) = self.model.task_index(task_id) else {
            self.broke(Violation::UnknownTask {
                at: step.at.clone(),
                task: task_id.to_string(),
            });
            return;
        };
        self.check_task_claim(step, t, cooperate);
        self.check_task_work(step, t);
        self.check_prerequisites(step, t);
        self.work_on(step, t);
    }

    /// The action kind fits its agent count, and task `t` is not done already.
    fn check_task_claim(&mut self, step: &Step, t: usize, cooperate: bool) {
        let task = &self.model.tasks[t];
        let at = || step.at.clone();
        let n = step.agents.len();
        if !cooperate && n != 1 {
            self.broke(Violation::ExecuteNotOneAgent { at: at() });
        }
        if cooperate && n < 2 {
            self.broke(Violation::CooperateTooFew { at: at() });
        }
        if task.already_done {
            self.broke(Violation::TaskAlreadyDone {
                at: at(),
                task: task.id.clone(),
            });
        }
        if self.task_end.contains_key(&t) {
            self.broke(Violation::TaskDoneTwice {
                at: at(),
                task: task.id.clone(),
            });
        }
    }

    /// The coalition covers task `t`'s competences and takes its whole duration.
    fn check_task_work(&mut self, step: &Step, t: usize) {
        let model = self.model;
        let task = &model.tasks[t];
        let cover = step
            .agents
            .iter()
            .fold(0, |m, &i| m | model.agents[i].competences);
        let lacking = task.competences & !cover;
        if lacking != 0 {
            self.broke(Violation::MissingCompetences {
                at: step.at.clone(),
                task: task.id.clone(),
                missing: model
                    .competence_names_in(lacking)
                    .into_iter()
                    .map(String::from)
                    .collect(),
            });
        }
        let took = step.end - step.start;
        if took < task.duration_s - TIME_TOL {
            self.broke(Violation::TaskTooShort {
                at: step.at.clone(),
                task: task.id.clone(),
                lasts_s: task.duration_s,
                took_s: took,
            });
        }
    }

    /// Every agent of the step is at task `t`, spends its energy and is busy until the
    /// step ends; the task is done then.
    fn work_on(&mut self, step: &Step, t: usize) {
        let model = self.model;
        let task = &model.tasks[t];
        for &i in &step.agents {
            if self.agents[i].pos.distance(task.position) > POSITION_TOL {
                self.broke(Violation::NotAtTask {
                    at: step.at.clone(),
                    agent: model.agents[i].id.clone(),
                    task: task.id.clone(),
                });
            }
            let r = &mut self.agents[i];
            r.used += task.energy;
            r.busy_until = step.end;
        }
        self.task_end.insert(t, step.end);
    }

    /// Every task in `after` of task `t` (not already done) ended before the step.
    fn check_prerequisites(&mut self, step: &Step, t: usize) {
        let model = self.model;
        let task = &model.tasks[t];
        for &p in &task.after {
            let pred = &model.tasks[p];
            if pred.already_done {
                continue;
            }
            match self.task_end.get(&p) {
                None => self.broke(Violation::PrerequisiteNotDone {
                    at: step.at.clone(),
                    task: task.id.clone(),
                    prerequisite: pred.id.clone(),
                }),
                Some(&e) if e > step.start + TIME_TOL => {
                    self.broke(Violation::StartsBeforePrerequisite {
                        at: step.at.clone(),
                        task: task.id.clone(),
                        start_s: step.start,
                        prerequisite: pred.id.clone(),
                        prerequisite_end_s: e,
                    })
                }
                Some(_) => {}
            }
        }
    }

    /// The rules about the whole plan; its score when nothing was broken.
    fn finish(mut self, plan: &Plan) -> Result<Score, Vec<Violation>> {
        let model = self.model;
        for (h, help) in model.help.iter().enumerate() {
            if help.need == Need::Emergency
                && !self.served[h]
                && let Some(r) = possible_rescuer(model, help.astronaut, &self.rescuers)
            {
                self.broke(Violation::EmergencyNotServed {
                    astronaut: model.agents[help.astronaut].id.clone(),
                    rescuer: r.to_string(),
                });
            }
        }
        for (a, r) in model.agents.iter().zip(&self.agents) {
            if r.used > a.energy + ENERGY_TOL {
                self.violations.push(Violation::EnergyExceeded {
                    agent: a.id.clone(),
                    needs: r.used,
                    has: a.energy,
                });
            }
        }
        // An empty float sum is -0.0; adding 0.0 makes it the 0 a person expects.
        let value: f64 = self
            .task_end
            .keys()
            .map(|&t| model.tasks[t].value)
            .sum::<f64>()
            + 0.0;
        self.check_unassigned(plan);
        self.check_summary(plan, value);
        if self.violations.is_empty() {
            Ok(Score {
                rescue_arrival_s: self.rescue_arrival,
                value,
                makespan_s: self.makespan,
            })
        } else {
            Err(self.violations)
        }
    }

    /// Every task `unassigned` lists is a task of the scenario that is still to do:
    /// not done before the plan (`state.done`), not done by it, listed once.
    fn check_unassigned(&mut self, plan: &Plan) {
        let model = self.model;
        let mut seen: Vec<usize> = Vec::new();
        for u in &plan.unassigned {
            let task = u.task.clone();
            let Some(t) = model.task_index(&u.task) else {
                self.broke(Violation::UnassignedUnknownTask { task });
                continue;
            };
            if seen.contains(&t) {
                self.broke(Violation::UnassignedTwice { task });
            } else if model.tasks[t].already_done {
                self.broke(Violation::UnassignedAlreadyDone { task });
            } else if self.task_end.contains_key(&t) {
                self.broke(Violation::UnassignedButPlanned { task });
            }
            seen.push(t);
        }
    }

    /// The plan's own figures agree with the replay.
    fn check_summary(&mut self, plan: &Plan, value: f64) {
        let tasks_done = self.task_end.len();
        if plan.tasks_done != tasks_done {
            self.broke(Violation::TasksDoneMismatch {
                says: plan.tasks_done,
                actual: tasks_done,
            });
        }
        if (plan.value - value).abs() > VALUE_TOL {
            self.broke(Violation::ValueMismatch {
                says: plan.value,
                actual: value,
            });
        }
        if (plan.makespan_s - self.makespan).abs() > SUMMARY_TIME_TOL {
            self.broke(Violation::MakespanMismatch {
                says: plan.makespan_s,
                actual: self.makespan,
            });
        }
        let same_rescue = match (plan.rescue_arrival_s, self.rescue_arrival) {
            (None, None) => true,
            (Some(a), Some(b)) => (a - b).abs() <= SUMMARY_TIME_TOL,
            _ => false,
        };
        if !same_rescue {
            self.broke(Violation::RescueArrivalMismatch {
                says: plan.rescue_arrival_s,
                actual: self.rescue_arrival,
            });
        }
    }
}

/// An enabled agent with life support, not already rescuing someone, that has the
/// energy to reach `astronaut`.
fn possible_rescuer<'m>(model: &'m Model, astronaut: usize, rescuers: &[usize]) -> Option<&'m str> {
    let target = model.agents[astronaut].start;
    model
        .agents
        .iter()
        .enumerate()
        .filter(|&(i, a)| i != astronaut && a.life_support && !a.disabled)
        .filter(|(i, _)| !rescuers.contains(i))
        .filter(|&(i, _)| {
            !model
                .help
                .iter()
                .any(|h| h.astronaut == i && h.need == Need::Emergency)
        })
        .find(|(_, a)| a.travel_energy(a.start.distance(target)) <= a.energy + ENERGY_TOL)
        .map(|(_, a)| a.id.as_str())
}

#[cfg(test)]
mod tests;

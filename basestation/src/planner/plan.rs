//! The plan output of the spec (`spec/planning.md`, "Plan output") and its score.

use serde::{Deserialize, Serialize};

use super::model::{AgentSet, Model, Point, members};
use super::search_state::{ENERGY_EPS, Root, TIME_EPS, Timeline, VALUE_EPS};

/// One action of a plan, as the spec's JSON lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Action {
    /// A traverse.
    Goto {
        /// The one agent moving.
        agents: Vec<String>,
        /// Destination.
        to: [f64; 2],
        /// Departure, s.
        start_s: f64,
        /// Arrival, s.
        end_s: f64,
    },
    /// A task done by one agent.
    Execute {
        /// The one agent.
        agents: Vec<String>,
        /// Task id.
        task: String,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// A task done by a coalition of two or more agents.
    Cooperate {
        /// The members.
        agents: Vec<String>,
        /// Task id.
        task: String,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// A helper's travel to an astronaut who asked for help.
    Rescue {
        /// The helper.
        agents: Vec<String>,
        /// The astronaut.
        target: String,
        /// Departure, s.
        start_s: f64,
        /// Arrival at the astronaut, s.
        end_s: f64,
    },
}

impl Action {
    /// Start, s.
    pub fn start_s(&self) -> f64 {
        match self {
            Action::Goto { start_s, .. }
            | Action::Execute { start_s, .. }
            | Action::Cooperate { start_s, .. }
            | Action::Rescue { start_s, .. } => *start_s,
        }
    }

    /// End, s.
    pub fn end_s(&self) -> f64 {
        match self {
            Action::Goto { end_s, .. }
            | Action::Execute { end_s, .. }
            | Action::Cooperate { end_s, .. }
            | Action::Rescue { end_s, .. } => *end_s,
        }
    }

    /// The agents taking part.
    pub fn agents(&self) -> &[String] {
        match self {
            Action::Goto { agents, .. }
            | Action::Execute { agents, .. }
            | Action::Cooperate { agents, .. }
            | Action::Rescue { agents, .. } => agents,
        }
    }

    /// The task done, for execute and cooperate.
    pub fn task(&self) -> Option<&str> {
        match self {
            Action::Execute { task, .. } | Action::Cooperate { task, .. } => Some(task),
            _ => None,
        }
    }
}

/// A task the plan leaves undone, and what a user can do about it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unassigned {
    /// Task id.
    pub task: String,
    /// Why, phrased as something to act on.
    pub reason: String,
}

/// A plan in the spec's output format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Scenario name.
    pub scenario: String,
    /// Number of tasks done.
    pub tasks_done: usize,
    /// Total value of the tasks done.
    pub value: f64,
    /// Latest end over all actions, s.
    pub makespan_s: f64,
    /// Rescue arrival in an emergency.
    pub rescue_arrival_s: Option<f64>,
    /// Planning time, ms.
    pub elapsed_ms: f64,
    /// Nodes expanded.
    pub expansions: u64,
    /// Partial plans that ended a branch of the search.
    pub partial_plans: u64,
    /// The space allowed by the branching factor was searched completely.
    pub exhausted: bool,
    /// Every task not done, with a reason.
    pub unassigned: Vec<Unassigned>,
    /// Actions by start time.
    pub actions: Vec<Action>,
}

/// The spec's score: rescue arrival (emergency only), then value, then makespan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Earliest rescue arrival; `None` when no rescue is planned.
    pub rescue_arrival_s: Option<f64>,
    /// Total value.
    pub value: f64,
    /// Makespan, s.
    pub makespan_s: f64,
}

impl Score {
    /// Whether `self` is strictly better than `other` in the spec's lexicographic order.
    /// `emergency` says whether the rescue arrival is part of the comparison.
    pub fn better_than(&self, other: &Score, emergency: bool) -> bool {
        if emergency {
            let a = self.rescue_arrival_s.unwrap_or(f64::INFINITY);
            let b = other.rescue_arrival_s.unwrap_or(f64::INFINITY);
            if a < b - TIME_EPS {
                return true;
            }
            if a > b + TIME_EPS {
                return false;
            }
        }
        if self.value > other.value + VALUE_EPS {
            return true;
        }
        if self.value < other.value - VALUE_EPS {
            return false;
        }
        self.makespan_s < other.makespan_s - TIME_EPS
    }
}

impl Plan {
    /// The plan's score.
    pub fn score(&self) -> Score {
        Score {
            rescue_arrival_s: self.rescue_arrival_s,
            value: self.value,
            makespan_s: self.makespan_s,
        }
    }
}

/// Search figures copied into a plan.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct SearchStats {
    pub elapsed_ms: f64,
    pub expansions: u64,
    pub partial_plans: u64,
    pub exhausted: bool,
    /// Widest branching factor searched.
    pub width: usize,
}

/// Rounds to microseconds: the spec asks for at least 1 ms precision.
fn round_s(t: f64) -> f64 {
    (t * 1e6).round() / 1e6
}

fn ids(model: &Model, set: AgentSet) -> Vec<String> {
    members(set).map(|a| model.agents[a].id.clone()).collect()
}

/// Builds the output plan for `steps` (task, coalition) searched from `root`.
pub(crate) fn build_plan(
    model: &Model,
    root: &Root,
    steps: &[(usize, AgentSet)],
    stats: SearchStats,
) -> Plan {
    let mut actions = Vec::new();
    for s in &root.services {
        actions.push(Action::Rescue {
            agents: vec![model.agents[s.helper].id.clone()],
            target: model.agents[s.astronaut].id.clone(),
            start_s: round_s(s.start),
            end_s: round_s(s.arrival),
        });
    }
    let mut tl: Vec<Timeline> = root.timelines.clone();
    let mut task_end = vec![0.0f64; model.tasks.len()];
    let mut done: Vec<bool> = model.tasks.iter().map(|t| t.already_done).collect();
    let (mut value, mut makespan) = (0.0, root.makespan);
    for &(t, coalition) in steps {
        let task = &model.tasks[t];
        let mut start = task.after.iter().map(|&p| task_end[p]).fold(0.0, f64::max);
        for m in members(coalition) {
            let d = tl[m].pos.distance(task.position);
            start = start.max(tl[m].free_at + model.agents[m].travel_s(d));
        }
        let end = start + task.duration_s;
        for m in members(coalition) {
            let agent = &model.agents[m];
            let d = tl[m].pos.distance(task.position);
            if d > 0.0 {
                actions.push(Action::Goto {
                    agents: vec![agent.id.clone()],
                    to: [task.position.x, task.position.y],
                    start_s: round_s(tl[m].free_at),
                    end_s: round_s(tl[m].free_at + agent.travel_s(d)),
                });
            }
            tl[m] = Timeline {
                pos: task.position,
                free_at: end,
                energy_left: tl[m].energy_left - agent.travel_energy(d) - task.energy,
            };
        }
        let (agents, start_s, end_s) = (ids(model, coalition), round_s(start), round_s(end));
        actions.push(if coalition.count_ones() == 1 {
            Action::Execute {
                agents,
                task: task.id.clone(),
                start_s,
                end_s,
            }
        } else {
            Action::Cooperate {
                agents,
                task: task.id.clone(),
                start_s,
                end_s,
            }
        });
        done[t] = true;
        task_end[t] = end;
        value += task.value;
        makespan = f64::max(makespan, end);
    }
    // Stable: a goto pushed before its task stays before it on equal start times.
    actions.sort_by(|a, b| a.start_s().total_cmp(&b.start_s()));
    let unassigned = unassigned(model, root, &tl, &done, stats);
    Plan {
        scenario: model.name.clone(),
        tasks_done: steps.len(),
        value,
        makespan_s: round_s(makespan),
        rescue_arrival_s: root.rescue_arrival.map(round_s),
        elapsed_ms: (stats.elapsed_ms * 1000.0).round() / 1000.0,
        expansions: stats.expansions,
        partial_plans: stats.partial_plans,
        exhausted: stats.exhausted,
        unassigned,
        actions,
    }
}

/// A reason for every task that is neither planned nor already done.
fn unassigned(
    model: &Model,
    root: &Root,
    end: &[Timeline],
    done: &[bool],
    stats: SearchStats,
) -> Vec<Unassigned> {
    let usable = root.active;
    let have = model.competences_of(usable);
    let affordable = |t: usize, tl: &[Timeline]| {
        let task = &model.tasks[t];
        task.coalitions.iter().any(|&c| {
            c & !usable == 0
                && members(c).all(|m| {
                    let agent = &model.agents[m];
                    let d = tl[m].pos.distance(task.position);
                    tl[m].energy_left + ENERGY_EPS >= agent.travel_energy(d) + task.energy
                })
        })
    };
    let mut out = Vec::new();
    for (t, task) in model.tasks.iter().enumerate() {
        if done[t] {
            continue;
        }
        let missing = task.competences & !have;
        let blocked: Vec<&str> = task
            .after
            .iter()
            .filter(|&&p| !done[p])
            .map(|&p| model.tasks[p].id.as_str())
            .collect();
        let reason = if missing != 0 {
            format!(
                "no available agent or coalition has {} - add an agent with it or re-enable one",
                model.competence_list(missing)
            )
        } else if !affordable(t, &root.timelines) {
            "not enough energy in any capable agent or coalition even with no other work - recharge or move it closer".to_string()
        } else if !blocked.is_empty() {
            format!(
                "needs {} done first, which this plan does not do",
                blocked.join(", ")
            )
        } else if !affordable(t, end) {
            "not enough energy left in any capable agent after its planned work - recharge or drop lower-value tasks".to_string()
        } else if stats.exhausted {
            format!(
                "no better plan includes it within branching factor {} - raise --branching",
                stats.width
            )
        } else {
            "the search ran out of time before scheduling it - raise --time-limit-ms".to_string()
        };
        out.push(Unassigned {
            task: task.id.clone(),
            reason,
        });
    }
    out
}

/// The expected energy of every agent over the plan, as (time s, energy) steps per
/// agent, for plotting (thesis Figure 4.4).
pub fn energy_profile(model: &Model, plan: &Plan) -> Vec<Vec<(f64, f64)>> {
    let mut pos: Vec<Point> = model.agents.iter().map(|a| a.start).collect();
    let mut series: Vec<Vec<(f64, f64)>> =
        model.agents.iter().map(|a| vec![(0.0, a.energy)]).collect();
    for action in &plan.actions {
        for id in action.agents() {
            let Some(i) = model.agent_index(id) else {
                continue;
            };
            let agent = &model.agents[i];
            let used = match action {
                Action::Goto { to, .. } => {
                    let d = pos[i].distance((*to).into());
                    pos[i] = (*to).into();
                    agent.travel_energy(d)
                }
                Action::Rescue { target, .. } => {
                    let Some(j) = model.agent_index(target) else {
                        continue;
                    };
                    let d = pos[i].distance(pos[j]);
                    pos[i] = pos[j];
                    agent.travel_energy(d)
                }
                Action::Execute { task, .. } | Action::Cooperate { task, .. } => model
                    .task_index(task)
                    .map_or(0.0, |t| model.tasks[t].energy),
            };
            let last = series[i].last().map_or(agent.energy, |p| p.1);
            series[i].push((action.end_s(), last - used));
        }
    }
    series
}

//! The world model the planner searches over, compiled from a validated scenario.
//!
//! Ids become indices, competence names become bit masks and the minimal coalitions
//! of every task are enumerated once (among its nearest holders of each competence),
//! so the search never touches a string.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

use super::scenario::{AgentKind, Scenario};

/// Most agents a scenario may hold: coalitions and agent sets are `u128` masks.
pub const MAX_AGENTS: usize = 128;

/// For each competence a task needs, how many of its holders (the nearest to the task
/// at plan time 0) may be members of the task's coalitions.
///
/// Bounds a task needing c competences to at most `NEAREST_HOLDERS^c` minimal
/// coalitions: 99 rovers with 33 holding each of three competences would otherwise
/// give 35,937 coalitions for one task, and the search would drown in them. A farther
/// holder can only be better when the nearer ones are busy or short of energy, which
/// the search then plans around. Six keeps every team with at most six holders of a
/// competence - every built-in scenario and the brute-force tests - exactly as before.
pub const NEAREST_HOLDERS: usize = 6;

/// A point of the map, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// East, m.
    pub x: f64,
    /// North, m.
    pub y: f64,
}

impl Point {
    /// Euclidean distance, the spec's traverse metric.
    pub fn distance(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

impl From<[f64; 2]> for Point {
    fn from(p: [f64; 2]) -> Self {
        Point { x: p[0], y: p[1] }
    }
}

/// A set of agents as a bit mask over agent indices.
pub type AgentSet = u128;

/// A set of competences as a bit mask over [`Model::competence_names`].
pub type Competences = u64;

/// An agent of the model.
#[derive(Debug, Clone)]
pub struct Agent {
    /// Scenario id.
    pub id: String,
    /// Rover or astronaut.
    pub kind: AgentKind,
    /// Position at plan time 0.
    pub start: Point,
    /// Expected speed, m/s.
    pub speed_mps: f64,
    /// Energy available at plan time 0.
    pub energy: f64,
    /// Traverse cost per metre.
    pub energy_per_meter: f64,
    /// Competence mask.
    pub competences: Competences,
    /// Can rescue an astronaut.
    pub life_support: bool,
    /// Listed in `state.disabled`: never acts.
    pub disabled: bool,
}

impl Agent {
    /// Seconds to traverse `d` metres.
    pub fn travel_s(&self, d: f64) -> f64 {
        d / self.speed_mps
    }

    /// Energy to traverse `d` metres.
    pub fn travel_energy(&self, d: f64) -> f64 {
        d * self.energy_per_meter
    }
}

/// A task of the model.
#[derive(Debug, Clone)]
pub struct Task {
    /// Scenario id.
    pub id: String,
    /// Task type name.
    pub kind: String,
    /// Where it is done.
    pub position: Point,
    /// Required competence mask.
    pub competences: Competences,
    /// Expected duration, s.
    pub duration_s: f64,
    /// Energy charged to each member.
    pub energy: f64,
    /// Indices of the tasks that must end before it starts.
    pub after: Vec<usize>,
    /// Science value.
    pub value: f64,
    /// Listed in `state.done`.
    pub already_done: bool,
    /// Position in a topological order of `after` (the lowest index first among the
    /// tasks whose prerequisites are placed): the search's tie-break between steps that
    /// start at the same time. Equal to the index when every task lists only earlier
    /// ones in `after`.
    pub order: usize,
    /// Every minimal coalition of enabled agents that covers the competences, drawn
    /// from the [`NEAREST_HOLDERS`] holders of each competence nearest to the task.
    pub coalitions: Vec<AgentSet>,
}

/// What an open help request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// A life-support rescue: the rescuer and the astronaut then stop.
    Emergency,
    /// An agent holding this competence must come to the astronaut.
    Competence(Competences),
}

/// An open request for help, by index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Help {
    /// The astronaut asking.
    pub astronaut: usize,
    /// What is needed.
    pub need: Need,
}

/// The compiled model of one scenario.
#[derive(Debug, Clone)]
pub struct Model {
    /// Scenario name.
    pub name: String,
    /// Agents by index.
    pub agents: Vec<Agent>,
    /// Tasks by index.
    pub tasks: Vec<Task>,
    /// Competence names by bit.
    pub competence_names: Vec<String>,
    /// Open help requests.
    pub help: Vec<Help>,
}

/// A scenario whose names do not fit the model's masks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// More than 64 distinct competence names.
    #[error("scenario uses more than 64 distinct competences - merge some names")]
    TooManyCompetences,
    /// More than [`MAX_AGENTS`] agents.
    #[error("scenario has more than 128 agents - split the team")]
    TooManyAgents,
    /// An id that validation should have caught.
    #[error("scenario names unknown {what} \"{id}\" - validate it first")]
    UnknownId {
        /// `agent` or `task`.
        what: &'static str,
        /// The id.
        id: String,
    },
}

impl Model {
    /// Compiles a validated scenario.
    pub fn new(scenario: &Scenario) -> Result<Self, ModelError> {
        Self::compile(scenario, None)
    }

    /// Compiles a validated scenario, enumerating coalitions only until `deadline`:
    /// past it, a task keeps the coalitions found so far, or one greedy minimal cover
    /// if none was, so a planning call keeps its time limit however large the team.
    pub fn new_until(scenario: &Scenario, deadline: Instant) -> Result<Self, ModelError> {
        Self::compile(scenario, Some(deadline))
    }

    fn compile(scenario: &Scenario, deadline: Option<Instant>) -> Result<Self, ModelError> {
        if scenario.agents.len() > MAX_AGENTS {
            return Err(ModelError::TooManyAgents);
        }
        let mut names: Vec<String> = Vec::new();
        let mut bit = |name: &str| -> Result<Competences, ModelError> {
            let i = match names.iter().position(|n| n == name) {
                Some(i) => i,
                None => {
                    names.push(name.to_string());
                    names.len() - 1
                }
            };
            if i >= 64 {
                return Err(ModelError::TooManyCompetences);
            }
            Ok(1 << i)
        };
        let mut mask_of = |list: &[String]| -> Result<Competences, ModelError> {
            list.iter().try_fold(0, |m, c| Ok(m | bit(c)?))
        };
        let mut agents = Vec::with_capacity(scenario.agents.len());
        for a in &scenario.agents {
            agents.push(Agent {
                id: a.id.clone(),
                kind: a.kind,
                start: a.position.into(),
                speed_mps: a.speed,
                energy: a.energy,
                energy_per_meter: a.energy_per_meter,
                competences: mask_of(&a.competences)?,
                life_support: a.life_support,
                disabled: scenario.state.disabled.contains(&a.id),
            });
        }
        let task_ix: HashMap<&str, usize> = scenario
            .tasks
            .iter()
            .enumerate()
            .map(|(i, t)| (t.id.as_str(), i))
            .collect();
        let mut tasks = Vec::with_capacity(scenario.tasks.len());
        for t in &scenario.tasks {
            let after = t
                .after
                .iter()
                .map(|d| {
                    task_ix
                        .get(d.as_str())
                        .copied()
                        .ok_or_else(|| ModelError::UnknownId {
                            what: "task",
                            id: d.clone(),
                        })
                })
                .collect::<Result<Vec<_>, _>>()?;
            tasks.push(Task {
                id: t.id.clone(),
                kind: t.kind.clone(),
                position: t.position.into(),
                competences: mask_of(&t.competences)?,
                duration_s: t.duration,
                energy: t.energy,
                after,
                value: t.value,
                already_done: scenario.state.done.contains(&t.id),
                order: 0,
                coalitions: Vec::new(),
            });
        }
        for (t, order) in topological_order(&tasks).into_iter().enumerate() {
            tasks[t].order = order;
        }
        let mut help = Vec::new();
        for h in &scenario.state.help {
            let astronaut = agents
                .iter()
                .position(|a| a.id == h.astronaut)
                .ok_or_else(|| ModelError::UnknownId {
                    what: "agent",
                    id: h.astronaut.clone(),
                })?;
            let need = if h.is_emergency() {
                Need::Emergency
            } else {
                Need::Competence(bit(&h.kind)?)
            };
            help.push(Help { astronaut, need });
        }
        let enabled: Vec<usize> = (0..agents.len()).filter(|&i| !agents[i].disabled).collect();
        let team: Vec<(usize, Competences)> = enabled
            .iter()
            .map(|&i| (i, agents[i].competences))
            .collect();
        for task in &mut tasks {
            if deadline.is_some_and(|d| Instant::now() >= d) && task.competences != 0 {
                // Out of time: one cover by index, without ranking holders by distance.
                task.coalitions = greedy_cover(task.competences, &team).into_iter().collect();
                continue;
            }
            let members = nearest_holders(task, &agents, &enabled, NEAREST_HOLDERS);
            task.coalitions = minimal_coalitions(task.competences, &members, deadline);
        }
        Ok(Model {
            name: scenario.name.clone(),
            agents,
            tasks,
            competence_names: names,
            help,
        })
    }

    /// Whether an emergency is open.
    pub fn has_emergency(&self) -> bool {
        self.help.iter().any(|h| h.need == Need::Emergency)
    }

    /// The names in a competence mask, in bit order.
    pub fn competence_names_in(&self, mask: Competences) -> Vec<&str> {
        self.competence_names
            .iter()
            .enumerate()
            .filter(|(i, _)| mask & (1 << i) != 0)
            .map(|(_, n)| n.as_str())
            .collect()
    }

    /// The names in a competence mask, comma separated.
    pub fn competence_list(&self, mask: Competences) -> String {
        self.competence_names_in(mask).join(", ")
    }

    /// Agent index by id.
    pub fn agent_index(&self, id: &str) -> Option<usize> {
        self.agents.iter().position(|a| a.id == id)
    }

    /// Task index by id.
    pub fn task_index(&self, id: &str) -> Option<usize> {
        self.tasks.iter().position(|t| t.id == id)
    }

    /// Union of the competences of a set of agents.
    pub fn competences_of(&self, set: AgentSet) -> Competences {
        members(set).fold(0, |m, a| m | self.agents[a].competences)
    }
}

/// Agent indices in a set, lowest first.
pub fn members(set: AgentSet) -> impl Iterator<Item = usize> {
    let mut rest = set;
    std::iter::from_fn(move || {
        if rest == 0 {
            return None;
        }
        let i = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        Some(i)
    })
}

/// Each task's position in a topological order of `after`, lowest index first among
/// the tasks that are ready (Kahn's algorithm). Tasks on a cycle, which validation
/// rejects, are placed last in index order.
fn topological_order(tasks: &[Task]) -> Vec<usize> {
    let mut waiting: Vec<usize> = tasks.iter().map(|t| t.after.len()).collect();
    let mut dependants: Vec<Vec<usize>> = vec![Vec::new(); tasks.len()];
    for (t, task) in tasks.iter().enumerate() {
        for &p in &task.after {
            dependants[p].push(t);
        }
    }
    let mut ready: BinaryHeap<Reverse<usize>> = (0..tasks.len())
        .filter(|&t| waiting[t] == 0)
        .map(Reverse)
        .collect();
    let mut order = vec![usize::MAX; tasks.len()];
    let mut next = 0;
    while let Some(Reverse(t)) = ready.pop() {
        order[t] = next;
        next += 1;
        for &d in &dependants[t] {
            waiting[d] -= 1;
            if waiting[d] == 0 {
                ready.push(Reverse(d));
            }
        }
    }
    for o in order.iter_mut().filter(|o| **o == usize::MAX) {
        *o = next;
        next += 1;
    }
    order
}

/// The agents of `enabled` that may join coalitions for `task`, with their competence
/// masks, in index order: for each competence it needs, its `k` holders nearest to the
/// task (ties by index). A task that needs no competence may be done by anyone.
fn nearest_holders(
    task: &Task,
    agents: &[Agent],
    enabled: &[usize],
    k: usize,
) -> Vec<(usize, Competences)> {
    let mut chosen: AgentSet = 0;
    if task.competences == 0 {
        chosen = enabled.iter().fold(0, |s, &i| s | (1 << i));
    }
    let mut holders: Vec<(f64, usize)> = Vec::new();
    for bit in (0..Competences::BITS).filter(|b| task.competences & (1 << b) != 0) {
        holders.clear();
        holders.extend(
            enabled
                .iter()
                .filter(|&&i| agents[i].competences & (1 << bit) != 0)
                .map(|&i| (agents[i].start.distance(task.position), i)),
        );
        if holders.len() > k {
            holders.select_nth_unstable_by(k, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            holders.truncate(k);
        }
        chosen = holders.iter().fold(chosen, |s, &(_, i)| s | (1 << i));
    }
    members(chosen)
        .map(|i| (i, agents[i].competences))
        .collect()
}

/// Every minimal covering set of `agents` for `required`, smallest first; when
/// `deadline` passes, the ones found so far (or one greedy cover if none was).
///
/// The spec lets a planner restrict itself to minimal coalitions: a member that can be
/// dropped only adds travel and energy. A minimal coalition has at most one member per
/// required competence, so sizes above that are never enumerated.
fn minimal_coalitions(
    required: Competences,
    agents: &[(usize, Competences)],
    deadline: Option<Instant>,
) -> Vec<AgentSet> {
    if required == 0 {
        return agents.iter().map(|&(i, _)| 1 << i).collect();
    }
    let useful: Vec<(usize, Competences)> = agents
        .iter()
        .copied()
        .filter(|&(_, c)| c & required != 0)
        .collect();
    let max_size = (required.count_ones() as usize).min(useful.len());
    let mut found: Vec<AgentSet> = Vec::new();
    let mut pick = Vec::with_capacity(max_size);
    let mut tried = 0u32;
    let mut out_of_time = || {
        tried = tried.wrapping_add(1);
        deadline.is_some_and(|d| {
            tried.is_multiple_of(COMBINATIONS_PER_CLOCK_READ) && Instant::now() >= d
        })
    };
    if deadline.is_some_and(|d| Instant::now() >= d) {
        return greedy_cover(required, &useful).into_iter().collect();
    }
    for size in 1..=max_size {
        let finished = combinations(&useful, size, 0, &mut pick, &mut |combo| {
            if out_of_time() {
                return false;
            }
            let cover = |skip: Option<usize>| {
                (combo.iter().enumerate())
                    .filter(|&(k, _)| Some(k) != skip)
                    .fold(0, |m, (_, &(_, c))| m | c)
                    & required
            };
            // Each combination is a distinct set, so no duplicate check is needed:
            // it is kept when it covers and no member can be dropped.
            if cover(None) == required && (0..combo.len()).all(|k| cover(Some(k)) != required) {
                found.push(combo.iter().fold(0, |s: AgentSet, &(i, _)| s | (1 << i)));
            }
            true
        });
        if !finished {
            if found.is_empty() {
                found.extend(greedy_cover(required, &useful));
            }
            break;
        }
    }
    found
}

/// Combinations tried between reads of the clock while enumerating coalitions.
const COMBINATIONS_PER_CLOCK_READ: u32 = 256;

/// Calls `visit` on every `size`-subset of `items` from `from` on, until it returns
/// false; false if it did.
fn combinations(
    items: &[(usize, Competences)],
    size: usize,
    from: usize,
    pick: &mut Vec<(usize, Competences)>,
    visit: &mut impl FnMut(&[(usize, Competences)]) -> bool,
) -> bool {
    if pick.len() == size {
        return visit(pick);
    }
    for i in from..items.len() {
        if items.len() - i < size - pick.len() {
            break;
        }
        pick.push(items[i]);
        let go_on = combinations(items, size, i + 1, pick, visit);
        pick.pop();
        if !go_on {
            return false;
        }
    }
    true
}

/// One minimal cover of `required` by `agents`: the agent covering most of what is
/// still missing (lowest index on ties) until it is covered, then every member that can
/// be dropped is. `None` when the agents cannot cover it.
fn greedy_cover(required: Competences, agents: &[(usize, Competences)]) -> Option<AgentSet> {
    let mut chosen: Vec<(usize, Competences)> = Vec::new();
    let mut missing = required;
    while missing != 0 {
        let &best = agents
            .iter()
            .max_by_key(|&&(i, c)| ((c & missing).count_ones(), Reverse(i)))?;
        if best.1 & missing == 0 {
            return None;
        }
        missing &= !best.1;
        chosen.push(best);
    }
    let mut k = 0;
    while k < chosen.len() {
        let rest = (chosen.iter().enumerate())
            .filter(|&(j, _)| j != k)
            .fold(0, |m, (_, &(_, c))| m | c);
        if rest & required == required {
            chosen.remove(k);
        } else {
            k += 1;
        }
    }
    Some(chosen.iter().fold(0, |s: AgentSet, &(i, _)| s | (1 << i)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimal_coalitions_skip_supersets_and_useless_members() {
        // a0 {A}, a1 {B}, a2 {A,B}, a3 {C}: for {A,B} the minimal ones are {a2}, {a0,a1}.
        let agents = [(0, 0b001), (1, 0b010), (2, 0b011), (3, 0b100)];
        let mut got = minimal_coalitions(0b011, &agents, None);
        got.sort_unstable();
        assert_eq!(got, vec![0b0011, 0b0100]);
    }

    #[test]
    fn a_task_without_competences_can_be_done_by_any_single_agent() {
        let agents = [(0, 0b1), (2, 0b0)];
        assert_eq!(minimal_coalitions(0, &agents, None), vec![0b001, 0b100]);
    }

    #[test]
    fn only_the_nearest_holders_of_each_competence_may_join() {
        // Holders of A at 1..=8 m from the task, one holder of B far away.
        let agent = |x: f64, competences| Agent {
            id: String::new(),
            kind: AgentKind::Rover,
            start: Point { x, y: 0.0 },
            speed_mps: 1.0,
            energy: 1.0,
            energy_per_meter: 0.0,
            competences,
            life_support: false,
            disabled: false,
        };
        let mut agents: Vec<Agent> = (1..=8).rev().map(|x| agent(f64::from(x), 0b01)).collect();
        agents.push(agent(100.0, 0b10));
        let task = Task {
            id: String::new(),
            kind: String::new(),
            position: Point::default(),
            competences: 0b11,
            duration_s: 0.0,
            energy: 0.0,
            after: Vec::new(),
            value: 1.0,
            already_done: false,
            order: 0,
            coalitions: Vec::new(),
        };
        let enabled: Vec<usize> = (0..agents.len()).collect();
        let got: Vec<usize> = nearest_holders(&task, &agents, &enabled, 3)
            .into_iter()
            .map(|(i, _)| i)
            .collect();
        // Indices 5, 6, 7 stand at 3, 2 and 1 m; 8 is the only B.
        assert_eq!(got, vec![5, 6, 7, 8]);
    }

    #[test]
    fn the_topological_order_puts_prerequisites_first_and_is_the_index_otherwise() {
        let task = |after: Vec<usize>| Task {
            id: String::new(),
            kind: String::new(),
            position: Point::default(),
            competences: 0,
            duration_s: 0.0,
            energy: 0.0,
            after,
            value: 1.0,
            already_done: false,
            order: 0,
            coalitions: Vec::new(),
        };
        // t0 after t2, t1 free, t2 after t3, t3 free.
        let tasks = [task(vec![2]), task(vec![]), task(vec![3]), task(vec![])];
        assert_eq!(topological_order(&tasks), vec![3, 0, 2, 1]);
        let chain = [task(vec![]), task(vec![0]), task(vec![1])];
        assert_eq!(topological_order(&chain), vec![0, 1, 2]);
    }

    #[test]
    fn members_lists_set_bits_in_order() {
        assert_eq!(members(0b1010_0001).collect::<Vec<_>>(), vec![0, 5, 7]);
    }
}

//! One partial plan under construction: apply a step, undo it, list the next steps.
//!
//! The search walks the tree with a single mutable state (apply on the way down, undo
//! on the way up), so an expansion allocates nothing.
//!
//! Steps are appended in canonical order, by (start time, topological order of
//! `after`): every plan of the model has exactly one such order, because a task starts
//! no earlier than each member's previous task ends and than each of its `after` tasks
//! ends (thesis 3.3.2, "agent dependency" and "task dependency"); a task that starts
//! with a zero-length prerequisite still comes after it, whatever their indices. Requiring that order keeps the thesis's
//! branching over every agent while visiting each plan once instead of once per
//! interleaving of the agents' timelines.

use super::model::{AgentSet, Model, Point, members};

/// Energy slack for floating point sums, energy units.
pub(crate) const ENERGY_EPS: f64 = 1e-9;
/// Value comparisons slack.
pub(crate) const VALUE_EPS: f64 = 1e-9;
/// Time comparisons slack, s.
pub(crate) const TIME_EPS: f64 = 1e-9;

/// Where an agent is and when it is free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Timeline {
    /// Position after its last action.
    pub pos: Point,
    /// End of its last action, s.
    pub free_at: f64,
    /// Energy it still has.
    pub energy_left: f64,
}

/// A help request served before any task: the helper travels to the astronaut.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct HelpService {
    /// The agent sent.
    pub helper: usize,
    /// The astronaut served.
    pub astronaut: usize,
    /// A rescue (both then stop) rather than a competence delivery.
    pub emergency: bool,
    /// When the helper sets off, s.
    pub start: f64,
    /// When it arrives, s.
    pub arrival: f64,
}

/// Where the search starts: the agents after the help requests are served.
#[derive(Debug, Clone)]
pub(crate) struct Root {
    /// Every agent's timeline at the root.
    pub timelines: Vec<Timeline>,
    /// Agents that may still act.
    pub active: AgentSet,
    /// Help requests served at the root.
    pub services: Vec<HelpService>,
    /// Arrival of the rescuer, when an emergency is served.
    pub rescue_arrival: Option<f64>,
    /// Latest end over the root's actions.
    pub makespan: f64,
}

/// A candidate next step: a task, the coalition doing it and its times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Child {
    /// Task index.
    pub task: usize,
    /// Members.
    pub coalition: AgentSet,
    /// Start, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
    /// The thesis's g(n): makespan of the plan with this step.
    pub g: f64,
}

#[derive(Debug, Clone, Copy)]
struct Applied {
    child: Child,
    undo_from: usize,
    prev_makespan: f64,
    prev_last: Option<(f64, usize)>,
}

/// The partial plan being searched.
pub(crate) struct SearchState<'m> {
    model: &'m Model,
    timelines: Vec<Timeline>,
    active: AgentSet,
    done: Vec<bool>,
    task_end: Vec<f64>,
    steps: Vec<Applied>,
    undo: Vec<(usize, Timeline)>,
    value: f64,
    makespan: f64,
    /// Start and topological order of the last step: the canonical order's position.
    last: Option<(f64, usize)>,
    ready: Vec<(usize, f64)>,
    closest: Vec<(f64, usize)>,
    /// Per task, the agents in some coalition of active agents for it: whether an
    /// agent can take part is then one mask test, not a scan of the coalitions.
    usable: Vec<AgentSet>,
}

impl<'m> SearchState<'m> {
    /// The state at `root`.
    pub fn new(model: &'m Model, root: &Root) -> Self {
        SearchState {
            model,
            timelines: root.timelines.clone(),
            active: root.active,
            done: model.tasks.iter().map(|t| t.already_done).collect(),
            // Tasks done before the plan ended before time 0.
            task_end: vec![0.0; model.tasks.len()],
            steps: Vec::with_capacity(model.tasks.len()),
            undo: Vec::new(),
            value: 0.0,
            makespan: root.makespan,
            last: None,
            ready: Vec::with_capacity(model.tasks.len()),
            closest: Vec::new(),
            usable: (model.tasks.iter())
                .map(|t| {
                    (t.coalitions.iter())
                        .filter(|&&c| c & !root.active == 0)
                        .fold(0, |u, &c| u | c)
                })
                .collect(),
        }
    }

    /// Total value of the tasks planned so far.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// Latest end time so far.
    pub fn makespan(&self) -> f64 {
        self.makespan
    }

    /// The steps planned so far as (task, coalition).
    pub fn step_list(&self) -> Vec<(usize, AgentSet)> {
        self.steps
            .iter()
            .map(|s| (s.child.task, s.child.coalition))
            .collect()
    }

    /// Plans `child` (one produced by [`Self::children`] at this node).
    pub fn apply(&mut self, child: Child) {
        let undo_from = self.undo.len();
        let task = &self.model.tasks[child.task];
        for m in members(child.coalition) {
            let tl = &mut self.timelines[m];
            self.undo.push((m, *tl));
            let agent = &self.model.agents[m];
            let d = tl.pos.distance(task.position);
            tl.energy_left -= agent.travel_energy(d) + task.energy;
            tl.pos = task.position;
            tl.free_at = child.end;
        }
        self.steps.push(Applied {
            child,
            undo_from,
            prev_makespan: self.makespan,
            prev_last: self.last,
        });
        self.done[child.task] = true;
        self.task_end[child.task] = child.end;
        self.value += task.value;
        self.makespan = child.g;
        self.last = Some((child.start, task.order));
    }

    /// Takes back the last step; false at the root.
    pub fn undo(&mut self) -> bool {
        let Some(step) = self.steps.pop() else {
            return false;
        };
        for (m, tl) in self.undo.drain(step.undo_from..) {
            self.timelines[m] = tl;
        }
        self.done[step.child.task] = false;
        self.value -= self.model.tasks[step.child.task].value;
        self.makespan = step.prev_makespan;
        self.last = step.prev_last;
        true
    }

    /// The applicable next steps, best g first, for a branching factor of `width`.
    ///
    /// Branching control (thesis 3.3.2): for each agent only the `width` closest
    /// applicable tasks are kept (applicable: its `after` tasks are done, the agent can
    /// afford to go there and do it, and it belongs to a coalition of agents still
    /// active), each with every minimal coalition of that agent for it. Steps out of
    /// canonical order are dropped after that choice, so the order never changes which
    /// tasks count as closest.
    pub fn children(&mut self, width: usize, out: &mut Vec<Child>) {
        out.clear();
        self.collect_ready();
        let model = self.model;
        for a in members(self.active) {
            let here = self.timelines[a];
            let agent = &model.agents[a];
            self.closest.clear();
            for (k, &(t, _)) in self.ready.iter().enumerate() {
                if self.usable[t] & (1 << a) == 0 {
                    continue;
                }
                let task = &model.tasks[t];
                let d = here.pos.distance(task.position);
                if here.energy_left + ENERGY_EPS >= agent.travel_energy(d) + task.energy {
                    self.closest.push((d, k));
                }
            }
            if self.closest.len() > width {
                self.closest
                    .select_nth_unstable_by(width, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                self.closest.truncate(width);
            }
            for i in 0..self.closest.len() {
                let (t, pred_end) = self.ready[self.closest[i].1];
                for &c in &model.tasks[t].coalitions {
                    if c & (1 << a) == 0 || c & !self.active != 0 {
                        continue;
                    }
                    if let Some(child) = self.evaluate(t, c, pred_end) {
                        out.push(child);
                    }
                }
            }
        }
        // A coalition reached through several of its members is listed once; sorting
        // keeps this linear-logarithmic where a scan per child was quadratic in big teams.
        out.sort_unstable_by_key(|c| (c.task, c.coalition));
        out.dedup_by_key(|c| (c.task, c.coalition));
        out.sort_unstable_by(|x, y| {
            x.g.total_cmp(&y.g)
                .then(x.end.total_cmp(&y.end))
                .then(x.task.cmp(&y.task))
                .then(x.coalition.cmp(&y.coalition))
        });
    }

    /// The step doing `t` with `coalition` next, if it is applicable here.
    pub fn step(&self, t: usize, coalition: AgentSet) -> Option<Child> {
        let task = &self.model.tasks[t];
        if self.done[t] || coalition & !self.active != 0 {
            return None;
        }
        let mut pred_end = 0.0f64;
        for &p in &task.after {
            if !self.done[p] {
                return None;
            }
            pred_end = pred_end.max(self.task_end[p]);
        }
        self.evaluate(t, coalition, pred_end)
    }

    /// Tasks not done whose `after` tasks are all done, with the latest of their ends.
    fn collect_ready(&mut self) {
        self.ready.clear();
        for (t, task) in self.model.tasks.iter().enumerate() {
            if self.done[t] {
                continue;
            }
            let mut pred_end = 0.0f64;
            let mut ok = true;
            for &p in &task.after {
                if !self.done[p] {
                    ok = false;
                    break;
                }
                pred_end = pred_end.max(self.task_end[p]);
            }
            if ok {
                self.ready.push((t, pred_end));
            }
        }
    }

    /// Times of `task` done by `coalition` next, if every member can afford it and it
    /// keeps the canonical order.
    fn evaluate(&self, t: usize, coalition: AgentSet, pred_end: f64) -> Option<Child> {
        let task = &self.model.tasks[t];
        let mut start = pred_end;
        for m in members(coalition) {
            let tl = &self.timelines[m];
            let agent = &self.model.agents[m];
            let d = tl.pos.distance(task.position);
            if tl.energy_left + ENERGY_EPS < agent.travel_energy(d) + task.energy {
                return None;
            }
            start = start.max(tl.free_at + agent.travel_s(d));
        }
        if let Some((last_start, last_order)) = self.last
            && (start < last_start || (start == last_start && task.order <= last_order))
        {
            return None;
        }
        let end = start + task.duration_s;
        Some(Child {
            task: t,
            coalition,
            start,
            end,
            g: self.makespan.max(end),
        })
    }

    /// An optimistic bound on any completion of this partial plan: the most value it
    /// could reach, and the least makespan it could have if it reached all of it.
    ///
    /// A task counts when some coalition could still afford the straight traverse to it
    /// (by the triangle inequality no route is cheaper) plus its energy; its earliest
    /// end assumes the members go there directly. Later steps start no earlier than
    /// the last one (canonical order).
    pub fn bound(&self) -> (f64, f64) {
        let model = self.model;
        let floor = self.last.map_or(0.0, |(s, _)| s);
        let mut value = self.value;
        let mut makespan = self.makespan;
        for (t, task) in model.tasks.iter().enumerate() {
            if self.done[t] {
                continue;
            }
            let mut pred_end = floor;
            for &p in &task.after {
                if self.done[p] {
                    pred_end = pred_end.max(self.task_end[p]);
                }
            }
            let mut best_end = f64::INFINITY;
            'coalitions: for &c in &task.coalitions {
                if c & !self.active != 0 {
                    continue;
                }
                let mut start = pred_end;
                for m in members(c) {
                    let tl = &self.timelines[m];
                    let agent = &model.agents[m];
                    let d = tl.pos.distance(task.position);
                    if tl.energy_left + ENERGY_EPS < agent.travel_energy(d) + task.energy {
                        continue 'coalitions;
                    }
                    start = start.max(tl.free_at + agent.travel_s(d));
                }
                best_end = best_end.min(start + task.duration_s);
            }
            if best_end.is_finite() {
                value += task.value;
                makespan = makespan.max(best_end);
            }
        }
        (value, makespan)
    }
}

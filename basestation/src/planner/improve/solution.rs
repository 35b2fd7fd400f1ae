//! A plan as the improvement phase edits it: one route per agent and one coalition per
//! planned task, timed by a forward pass over the spec's rules.
//!
//! The times follow the spec exactly: a task starts at the latest of its members'
//! arrivals and the ends of its `after` tasks (thesis 3.3.2, agent and task
//! dependencies), so a route order fixes the whole schedule. The forward pass uses the
//! same arithmetic, in the same order per agent, as the tree search's
//! [`SearchState`], so a plan replays there to the bit; [`Context::steps`] does that
//! replay before any plan leaves this module.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::planner::model::{AgentSet, Model, members};
use crate::planner::search_state::{ENERGY_EPS, Root, SearchState};

/// A plan as the tree search would have built it: its root and canonical steps, with
/// the value and makespan the tree search computes for them.
pub(crate) struct Found {
    /// Its root.
    pub root: usize,
    /// Canonical steps.
    pub steps: Vec<(usize, AgentSet)>,
    /// Total value.
    pub value: f64,
    /// Makespan, s.
    pub makespan: f64,
}

/// The fixed facts the improvement phase needs about one root of the search.
pub(crate) struct Context<'m> {
    /// The compiled model.
    pub model: &'m Model,
    /// The root planned from (rescues already served).
    pub root: &'m Root,
    /// Its index among the search's roots.
    pub root_index: usize,
    /// Each task's minimal coalitions among the root's active agents.
    pub coalitions: Vec<Vec<AgentSet>>,
    /// The tasks that list each task in `after`.
    pub dependants: Vec<Vec<usize>>,
    /// Tasks that may be planned: not done before, with at least one coalition.
    pub plannable: Vec<usize>,
    /// Distances between tasks, row-major, when the model is small enough to keep
    /// them (the same `Point::distance` values, so times still replay to the bit).
    between: Vec<f64>,
    /// Distance from each agent's root position to each task, agent-major; empty
    /// when the call ran out of time while filling it.
    from_origin: Vec<f64>,
}

/// Most tasks for which [`Context`] keeps the table of distances between tasks.
const DISTANCE_TABLE_TASKS: usize = 1000;

/// Where an agent is before a task: its root position or the task it did last.
pub(crate) const ORIGIN: usize = usize::MAX;

impl<'m> Context<'m> {
    /// The context of root `root_index`; a table of distances (between tasks, or
    /// from the agents' root positions) is left out if `halt` says to stop while it
    /// is being filled, and its distances are then computed when asked for.
    pub fn new(
        model: &'m Model,
        roots: &'m [Root],
        root_index: usize,
        halt: &dyn Fn() -> bool,
    ) -> Self {
        let root = &roots[root_index];
        let coalitions: Vec<Vec<AgentSet>> = model
            .tasks
            .iter()
            .map(|t| {
                t.coalitions
                    .iter()
                    .copied()
                    .filter(|&c| c & !root.active == 0)
                    .collect()
            })
            .collect();
        let mut dependants = vec![Vec::new(); model.tasks.len()];
        for (t, task) in model.tasks.iter().enumerate() {
            for &p in &task.after {
                dependants[p].push(t);
            }
        }
        let plannable = (0..model.tasks.len())
            .filter(|&t| !model.tasks[t].already_done && !coalitions[t].is_empty())
            .collect();
        let n = model.tasks.len();
        let mut between = Vec::new();
        if n <= DISTANCE_TABLE_TASKS {
            between = vec![0.0; n * n];
            for a in 0..n {
                if a % 64 == 63 && halt() {
                    between = Vec::new();
                    break;
                }
                for b in a + 1..n {
                    let d = model.tasks[a].position.distance(model.tasks[b].position);
                    between[a * n + b] = d;
                    between[b * n + a] = d;
                }
            }
        }
        let mut from_origin = Vec::with_capacity(root.timelines.len() * n);
        for (m, tl) in root.timelines.iter().enumerate() {
            if m % 16 == 15 && halt() {
                // Out of time: distances are then computed when asked for. A plan of
                // the walk is still adopted (replayed) after the halt, so no entry may
                // be left unknown.
                from_origin = Vec::new();
                break;
            }
            from_origin.extend(model.tasks.iter().map(|t| tl.pos.distance(t.position)));
        }
        Context {
            model,
            root,
            root_index,
            coalitions,
            dependants,
            plannable,
            between,
            from_origin,
        }
    }

    /// Distance agent `m` travels to task `t` from `prev` (a task, or [`ORIGIN`]).
    #[inline]
    pub fn distance(&self, m: usize, prev: usize, t: usize) -> f64 {
        let n = self.model.tasks.len();
        if prev == ORIGIN {
            match self.from_origin.get(m * n + t) {
                Some(&d) => d,
                None => self.root.timelines[m]
                    .pos
                    .distance(self.model.tasks[t].position),
            }
        } else if self.between.is_empty() {
            self.model.tasks[prev]
                .position
                .distance(self.model.tasks[t].position)
        } else {
            self.between[prev * n + t]
        }
    }

    /// When agent `m` is free before its first task.
    pub fn free_at_origin(&self, m: usize) -> f64 {
        self.root.timelines[m].free_at
    }

    /// The plan as canonical search steps with its value and makespan, replayed
    /// through the tree search's own state, or `None` if that replay disagrees.
    ///
    /// Steps are sorted by (start, topological order), the search's canonical order;
    /// the replay re-checks every coalition, prerequisite and energy budget.
    pub fn found(&self, sol: &Solution) -> Option<Found> {
        let mut tasks = sol.planned_tasks();
        tasks.sort_by(|&a, &b| {
            sol.timing.start[a]
                .total_cmp(&sol.timing.start[b])
                .then(self.model.tasks[a].order.cmp(&self.model.tasks[b].order))
        });
        let mut state = SearchState::new(self.model, self.root);
        for t in tasks {
            let child = state.step(t, sol.coalition[t])?;
            state.apply(child);
        }
        Some(Found {
            root: self.root_index,
            steps: state.step_list(),
            value: state.value(),
            makespan: state.makespan(),
        })
    }

    /// The solution doing `steps` (a plan of the tree search) from this root.
    pub fn solution(&self, steps: &[(usize, AgentSet)], sched: &mut Scheduler) -> Solution {
        let mut sol = Solution::empty(self);
        for &(t, c) in steps {
            for m in members(c) {
                sol.routes[m].push(t);
                sol.stamp[m] = new_stamp();
            }
            sol.coalition[t] = c;
            sol.planned += 1;
        }
        if !sched.run(
            self,
            &sol.routes,
            &sol.coalition,
            sol.planned,
            &mut sol.timing,
        ) {
            // A search plan always replays; an empty plan is the safe fallback.
            debug_assert!(false, "a plan of the search does not replay");
            return Solution::empty(self);
        }
        sol
    }
}

/// The times and energies of a solution, as the forward pass computes them.
#[derive(Debug, Clone, Default)]
pub(crate) struct Timing {
    /// Start of each planned task, s.
    pub start: Vec<f64>,
    /// End of each planned task, s.
    pub end: Vec<f64>,
    /// When each agent is free after its route, s.
    pub free_at: Vec<f64>,
    /// Energy each agent has left after its route.
    pub energy_left: Vec<f64>,
    /// Total value of the planned tasks.
    pub value: f64,
    /// Latest end over the root's actions and every planned task, s.
    pub makespan: f64,
    /// For each planned task, the task whose end or whose member's arrival from it
    /// fixed its start (`usize::MAX` when a member's start did): the critical chain.
    pub cause: Vec<usize>,
}

/// A plan being improved.
#[derive(Debug, Clone)]
pub(crate) struct Solution {
    /// Each agent's tasks in the order it does them.
    pub routes: Vec<Vec<usize>>,
    /// Each task's coalition; 0 when it is not planned.
    pub coalition: Vec<AgentSet>,
    /// Number of planned tasks.
    pub planned: usize,
    /// Times of the current routes.
    pub timing: Timing,
    /// Each route's stamp, new whenever the route changes (see [`new_stamp`]): two
    /// routes of one agent with the same stamp are the same route, and so, from the
    /// same root and once timed, have the same energy left at their end.
    pub stamp: Vec<u64>,
}

/// A stamp no route has had before.
pub(crate) fn new_stamp() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl Solution {
    /// The plan that does nothing beyond the root.
    pub fn empty(ctx: &Context<'_>) -> Self {
        let (agents, tasks) = (ctx.model.agents.len(), ctx.model.tasks.len());
        Solution {
            routes: vec![Vec::new(); agents],
            coalition: vec![0; tasks],
            planned: 0,
            stamp: (0..agents).map(|_| new_stamp()).collect(),
            timing: Timing {
                start: vec![0.0; tasks],
                end: vec![0.0; tasks],
                free_at: ctx.root.timelines.iter().map(|t| t.free_at).collect(),
                energy_left: ctx.root.timelines.iter().map(|t| t.energy_left).collect(),
                value: 0.0,
                makespan: ctx.root.makespan,
                cause: vec![usize::MAX; tasks],
            },
        }
    }

    /// Takes `t` out of every member's route (times are then stale).
    pub fn remove(&mut self, t: usize) {
        let c = self.coalition[t];
        if c == 0 {
            return;
        }
        for m in members(c) {
            if let Some(i) = self.routes[m].iter().position(|&x| x == t) {
                self.routes[m].remove(i);
            }
            self.stamp[m] = new_stamp();
        }
        self.coalition[t] = 0;
        self.planned -= 1;
    }

    /// The planned tasks, in index order.
    pub fn planned_tasks(&self) -> Vec<usize> {
        (0..self.coalition.len())
            .filter(|&t| self.coalition[t] != 0)
            .collect()
    }

    /// Whether every task of `after` of `t` is planned or done before.
    pub fn prerequisites_met(&self, ctx: &Context<'_>, t: usize) -> bool {
        ctx.model.tasks[t]
            .after
            .iter()
            .all(|&p| ctx.model.tasks[p].already_done || self.coalition[p] != 0)
    }
}

/// Scratch space of the forward pass, kept between calls so it allocates once.
#[derive(Debug, Default)]
pub(crate) struct Scheduler {
    cursor: Vec<usize>,
    last: Vec<usize>,
    scheduled: Vec<bool>,
    queued: Vec<bool>,
    ready: Vec<usize>,
    /// Tasks timed so far: the deterministic measure of work done.
    pub work: u64,
}

impl Scheduler {
    /// Times `routes` into `out`; false when they cannot be done: a member short of
    /// energy, a prerequisite not planned, or routes that wait on each other in a
    /// cycle.
    pub fn run(
        &mut self,
        ctx: &Context<'_>,
        routes: &[Vec<usize>],
        coalition: &[AgentSet],
        planned: usize,
        out: &mut Timing,
    ) -> bool {
        let model = ctx.model;
        let (agents, tasks) = (model.agents.len(), model.tasks.len());
        self.cursor.clear();
        self.cursor.resize(agents, 0);
        self.last.clear();
        self.last.resize(agents, ORIGIN);
        out.cause.resize(tasks, usize::MAX);
        self.scheduled.clear();
        self.scheduled.resize(tasks, false);
        self.queued.clear();
        self.queued.resize(tasks, false);
        self.ready.clear();
        out.start.resize(tasks, 0.0);
        out.end.resize(tasks, 0.0);
        out.free_at.clear();
        out.free_at
            .extend(ctx.root.timelines.iter().map(|t| t.free_at));
        out.energy_left.clear();
        out.energy_left
            .extend(ctx.root.timelines.iter().map(|t| t.energy_left));
        out.value = 0.0;
        out.makespan = ctx.root.makespan;
        for route in routes {
            if let Some(&t) = route.first() {
                self.offer(ctx, routes, coalition, t);
            }
        }
        let mut timed = 0;
        while let Some(t) = self.ready.pop() {
            let task = &model.tasks[t];
            // Same order of operations as `SearchState::evaluate` and `apply`.
            let mut start = 0.0f64;
            let mut cause = usize::MAX;
            for &p in &task.after {
                let end = if self.scheduled[p] { out.end[p] } else { 0.0 };
                if end > start {
                    cause = p;
                }
                start = start.max(end);
            }
            for m in members(coalition[t]) {
                let agent = &model.agents[m];
                let d = ctx.distance(m, self.last[m], t);
                if out.energy_left[m] + ENERGY_EPS < agent.travel_energy(d) + task.energy {
                    return false;
                }
                let arrival = out.free_at[m] + agent.travel_s(d);
                if arrival > start && self.last[m] != ORIGIN {
                    cause = self.last[m];
                }
                start = start.max(arrival);
            }
            out.cause[t] = cause;
            let end = start + task.duration_s;
            for m in members(coalition[t]) {
                let agent = &model.agents[m];
                let d = ctx.distance(m, self.last[m], t);
                out.energy_left[m] -= agent.travel_energy(d) + task.energy;
                out.free_at[m] = end;
                self.cursor[m] += 1;
                self.last[m] = t;
            }
            out.start[t] = start;
            out.end[t] = end;
            out.value += task.value;
            out.makespan = out.makespan.max(end);
            self.scheduled[t] = true;
            timed += 1;
            for m in members(coalition[t]) {
                if let Some(&next) = routes[m].get(self.cursor[m]) {
                    self.offer(ctx, routes, coalition, next);
                }
            }
            for &d in &ctx.dependants[t] {
                if coalition[d] != 0 {
                    self.offer(ctx, routes, coalition, d);
                }
            }
        }
        self.work += timed as u64 + 1;
        timed == planned
    }

    /// Queues `t` when every member has it next and its prerequisites are timed.
    fn offer(
        &mut self,
        ctx: &Context<'_>,
        routes: &[Vec<usize>],
        coalition: &[AgentSet],
        t: usize,
    ) {
        if self.queued[t] {
            return;
        }
        let heads = members(coalition[t]).all(|m| routes[m].get(self.cursor[m]) == Some(&t));
        let prerequisites = ctx.model.tasks[t]
            .after
            .iter()
            .all(|&p| ctx.model.tasks[p].already_done || self.scheduled[p]);
        if heads && prerequisites {
            self.queued[t] = true;
            self.ready.push(t);
        }
    }
}

//! Coalition-aware insertion: put one task into the routes of every member of one of
//! its coalitions, so that they arrive and start together.
//!
//! For each coalition and each member, every position in the member's route is a
//! slot: its arrival there and the push it gives to the member's next task follow
//! from the current times in constant time. Combinations of slots (one per member) are
//! ranked by that estimate: the task starts at the latest arrival and the end of its
//! `after` tasks (thesis 3.3.2). The best ranked are then timed exactly by the forward
//! pass, in order, until one is feasible: the pass also rejects combinations that would
//! make routes wait on each other in a cycle.

use std::time::Instant;

use crate::planner::improve::solution::{Context, ORIGIN, Scheduler, Solution, Timing, new_stamp};
use crate::planner::model::{AgentSet, members};
use crate::planner::rng::SplitMix64;
use crate::planner::search_state::ENERGY_EPS;

/// Most slot combinations ranked for one coalition; past it each member keeps only its
/// best slots.
const MAX_COMBINATIONS: usize = 512;
/// Exact timings tried per insertion, and how many feasible ones are enough. The
/// estimate ranks well enough that the first feasible one is kept: more trials cost
/// more than the better choice gains in the same time.
const MAX_TRIALS: usize = 3;
const ENOUGH_FEASIBLE: usize = 1;

/// Model size (tasks x agents) below which the insertion reads the clock less often
/// than once per task ranked: a ranking there takes about a microsecond.
const CLOCK_SIZE: usize = 6400;

/// How many rankings (or insertions) go between reads of the clock: up to 8 on a
/// small model, every one on a large one, whose rankings are slow.
pub(crate) fn clock_spacing(ctx: &Context<'_>) -> u64 {
    let size = (ctx.model.tasks.len() * ctx.model.agents.len()).max(1);
    (CLOCK_SIZE / size).clamp(1, 8) as u64
}

/// What an insertion minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Criterion {
    /// The makespan first, then how much the members' routes are pushed back.
    Time,
    /// The detour travelled first: saves energy for more tasks.
    Distance,
}

/// One position in one member's route.
#[derive(Debug, Clone, Copy)]
struct Slot {
    agent: usize,
    index: usize,
    arrival: f64,
    /// Start of the task that follows there, or infinity at the end of the route.
    next_start: f64,
    /// Travel from the inserted task to that next task, s.
    to_next_s: f64,
    /// Extra travel of the member for the insertion, s, weighted up by the share of
    /// its remaining energy the insertion takes (a tight agent's energy is scarcer).
    detour_s: f64,
    /// Local rank of the slot when the members' slots must be thinned.
    local: f64,
}

/// A ranked combination of slots, one per member.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    coalition: AgentSet,
    /// Offset into `Inserter::picked`.
    at: usize,
    key: f64,
}

/// Scratch space of the insertion, kept between calls.
#[derive(Debug, Default)]
pub(crate) struct Inserter {
    slots: Vec<Vec<Slot>>,
    /// Each agent's slots for the task being ranked, filled once per ranking (a
    /// member shared by several coalitions is not scanned again), and the ranking
    /// that filled them.
    by_agent: Vec<Vec<Slot>>,
    filled_in: Vec<u64>,
    ranking: u64,
    /// For each task and agent (task-major), the stamp of a route of that agent with
    /// no energy-feasible position for the task. Most tasks a step tries to add do
    /// not fit, and most routes did not change since they last did not fit.
    no_room: Vec<u64>,
    picked: Vec<Slot>,
    combo: Vec<usize>,
    candidates: Vec<Candidate>,
    trial: Timing,
    chosen: Timing,
    /// Past this instant an insertion stops ranking and fails: on a large model one
    /// insertion is long enough to matter to the time limit.
    deadline: Option<Instant>,
}

impl Inserter {
    /// An inserter that stops ranking at `deadline`.
    pub fn until(deadline: Instant) -> Self {
        Inserter {
            deadline: Some(deadline),
            ..Inserter::default()
        }
    }

    /// Inserts `t` into `sol` where `criterion` likes it best; false (and `sol`
    /// unchanged) when no coalition can do it. `noise` randomises the ranking.
    #[allow(clippy::too_many_arguments)]
    pub fn insert(
        &mut self,
        ctx: &Context<'_>,
        sched: &mut Scheduler,
        sol: &mut Solution,
        t: usize,
        criterion: Criterion,
        noise: f64,
        rng: &mut SplitMix64,
    ) -> bool {
        if sol.coalition[t] != 0 || !sol.prerequisites_met(ctx, t) {
            return false;
        }
        self.rank(ctx, sol, t, criterion, noise, rng);
        self.try_best(ctx, sched, sol, t, criterion)
    }

    /// The best estimated key of inserting `t`, without inserting it.
    pub fn estimate(
        &mut self,
        ctx: &Context<'_>,
        sol: &Solution,
        t: usize,
        criterion: Criterion,
    ) -> Option<f64> {
        if sol.coalition[t] != 0 || !sol.prerequisites_met(ctx, t) {
            return None;
        }
        let mut rng = SplitMix64::new(0);
        self.rank(ctx, sol, t, criterion, 0.0, &mut rng);
        self.candidates.iter().map(|c| c.key).min_by(f64::total_cmp)
    }

    /// Fills `candidates` with every ranked slot combination for `t`.
    fn rank(
        &mut self,
        ctx: &Context<'_>,
        sol: &Solution,
        t: usize,
        criterion: Criterion,
        noise: f64,
        rng: &mut SplitMix64,
    ) {
        self.candidates.clear();
        self.picked.clear();
        self.ranking += 1;
        let agents = ctx.model.agents.len();
        if self.by_agent.len() < agents {
            self.by_agent.resize_with(agents, Vec::new);
            self.filled_in.resize(agents, 0);
        }
        let cells = ctx.model.tasks.len() * agents;
        if self.no_room.len() != cells {
            self.no_room.clear();
            self.no_room.resize(cells, 0);
        }
        let task = &ctx.model.tasks[t];
        let pred_end = task
            .after
            .iter()
            .filter(|&&p| sol.coalition[p] != 0)
            .map(|&p| sol.timing.end[p])
            .fold(0.0f64, f64::max);
        let check_every = clock_spacing(ctx);
        for (i, &c) in ctx.coalitions[t].iter().enumerate() {
            // Reading the clock took an eighth of the improver's time on the 100-task
            // case when done for every ranking, so small models read it less often.
            let due = if i == 0 {
                self.ranking.is_multiple_of(check_every)
            } else {
                i.is_multiple_of(16)
            };
            if due && self.deadline.is_some_and(|d| Instant::now() >= d) {
                self.candidates.clear();
                return;
            }
            let n = c.count_ones() as usize;
            if self.slots.len() < n {
                self.slots.resize_with(n, Vec::new);
            }
            if members(c).any(|m| self.no_room[t * agents + m] == sol.stamp[m]) {
                continue;
            }
            let mut product = 1usize;
            let mut empty = false;
            for (k, m) in members(c).enumerate() {
                if self.filled_in[m] != self.ranking {
                    self.filled_in[m] = self.ranking;
                    self.fill_slots(ctx, sol, t, m);
                    if self.by_agent[m].is_empty() {
                        self.no_room[t * agents + m] = sol.stamp[m];
                    }
                }
                self.slots[k].clear();
                self.slots[k].extend_from_slice(&self.by_agent[m]);
                empty |= self.slots[k].is_empty();
                product = product.saturating_mul(self.slots[k].len());
            }
            if empty {
                continue;
            }
            if product > MAX_COMBINATIONS {
                let keep = (MAX_COMBINATIONS as f64)
                    .powf(1.0 / n as f64)
                    .floor()
                    .max(1.0) as usize;
                for slots in &mut self.slots[..n] {
                    slots.sort_by(|a, b| a.local.total_cmp(&b.local));
                    slots.truncate(keep);
                }
            }
            self.combinations(sol, c, n, pred_end, task.duration_s, criterion, noise, rng);
        }
    }

    /// Every energy-feasible position of `t` in the route of `m`, into `by_agent[m]`.
    fn fill_slots(&mut self, ctx: &Context<'_>, sol: &Solution, t: usize, m: usize) {
        let model = ctx.model;
        let task = &model.tasks[t];
        let agent = &model.agents[m];
        let route = &sol.routes[m];
        let out = &mut self.by_agent[m];
        out.clear();
        for i in 0..=route.len() {
            let (prev, free_at) = match i.checked_sub(1).map(|j| route[j]) {
                Some(p) => (p, sol.timing.end[p]),
                None => (ORIGIN, ctx.free_at_origin(m)),
            };
            let d_in = ctx.distance(m, prev, t);
            let (next_start, d_out, d_skip) = match route.get(i) {
                Some(&n) => (
                    sol.timing.start[n],
                    ctx.distance(m, t, n),
                    ctx.distance(m, prev, n),
                ),
                None => (f64::INFINITY, 0.0, 0.0),
            };
            let extra = d_in + d_out - d_skip;
            let energy = agent.travel_energy(extra) + task.energy;
            let left = sol.timing.energy_left[m];
            if left + ENERGY_EPS < energy {
                continue;
            }
            let share = (energy / left.max(ENERGY_EPS)).min(1.0);
            let arrival = free_at + agent.travel_s(d_in);
            let to_next_s = agent.travel_s(d_out);
            let push = if next_start.is_finite() {
                (arrival + task.duration_s + to_next_s - next_start).max(0.0)
            } else {
                0.0
            };
            out.push(Slot {
                agent: m,
                index: i,
                arrival,
                next_start,
                to_next_s,
                detour_s: agent.travel_s(extra) * (1.0 + 4.0 * share),
                local: arrival + push + agent.travel_s(extra),
            });
        }
    }

    /// Ranks every combination of the first `n` slot lists for coalition `c`.
    #[allow(clippy::too_many_arguments)]
    fn combinations(
        &mut self,
        sol: &Solution,
        c: AgentSet,
        n: usize,
        pred_end: f64,
        duration: f64,
        criterion: Criterion,
        noise: f64,
        rng: &mut SplitMix64,
    ) {
        self.combo.clear();
        self.combo.resize(n, 0);
        loop {
            let est = self.estimate_combo(sol, n, pred_end, duration, criterion);
            let key = if noise > 0.0 {
                est * (1.0 + noise * rng.next_f64())
            } else {
                est
            };
            let at = self.picked.len();
            for k in 0..n {
                self.picked.push(self.slots[k][self.combo[k]]);
            }
            self.candidates.push(Candidate {
                coalition: c,
                at,
                key,
            });
            // Odometer over the members' slots.
            let mut k = 0;
            loop {
                if k == n {
                    return;
                }
                self.combo[k] += 1;
                if self.combo[k] < self.slots[k].len() {
                    break;
                }
                self.combo[k] = 0;
                k += 1;
            }
        }
    }

    /// The estimated cost of the current combination.
    fn estimate_combo(
        &self,
        sol: &Solution,
        n: usize,
        pred_end: f64,
        duration: f64,
        criterion: Criterion,
    ) -> f64 {
        let mut start = pred_end;
        for k in 0..n {
            start = start.max(self.slots[k][self.combo[k]].arrival);
        }
        let end = start + duration;
        let makespan = sol.timing.makespan;
        let mut new_makespan = makespan.max(end);
        let (mut push_sum, mut detour, mut wait) = (0.0, 0.0, 0.0);
        for k in 0..n {
            let s = &self.slots[k][self.combo[k]];
            detour += s.detour_s;
            wait += start - s.arrival;
            if s.next_start.is_finite() {
                let push = (end + s.to_next_s - s.next_start).max(0.0);
                push_sum += push;
                // Pessimistic: the push travels to the end of the member's route.
                new_makespan = new_makespan.max(sol.timing.free_at[s.agent] + push);
            }
        }
        let grow = new_makespan - makespan;
        match criterion {
            Criterion::Time => 4.0 * grow + push_sum + 0.25 * detour + 0.1 * wait,
            Criterion::Distance => detour + 0.25 * grow + 0.05 * push_sum,
        }
    }

    /// Times the best candidates exactly and applies the best feasible one.
    fn try_best(
        &mut self,
        ctx: &Context<'_>,
        sched: &mut Scheduler,
        sol: &mut Solution,
        t: usize,
        criterion: Criterion,
    ) -> bool {
        let trials = self.candidates.len().min(MAX_TRIALS);
        if trials == 0 {
            return false;
        }
        if self.candidates.len() > trials {
            self.candidates
                .select_nth_unstable_by(trials - 1, |a, b| a.key.total_cmp(&b.key));
            self.candidates.truncate(trials);
        }
        self.candidates.sort_by(|a, b| a.key.total_cmp(&b.key));
        let before_makespan = sol.timing.makespan;
        let before_free: f64 = sol.timing.free_at.iter().sum();
        let mut best: Option<(f64, usize)> = None;
        let mut feasible = 0;
        for i in 0..trials {
            let cand = self.candidates[i];
            let n = cand.coalition.count_ones() as usize;
            self.place(sol, t, cand, n);
            let ok = sched.run(
                ctx,
                &sol.routes,
                &sol.coalition,
                sol.planned,
                &mut self.trial,
            );
            self.unplace(sol, t, cand, n);
            if !ok {
                continue;
            }
            feasible += 1;
            let grow = self.trial.makespan - before_makespan;
            let pushed = self.trial.free_at.iter().sum::<f64>() - before_free;
            let detour: f64 = self.picked[cand.at..cand.at + n]
                .iter()
                .map(|s| s.detour_s)
                .sum();
            let key = match criterion {
                Criterion::Time => 4.0 * grow + pushed + 0.25 * detour,
                Criterion::Distance => detour + 0.25 * grow + 0.05 * pushed,
            };
            if best.is_none_or(|(k, _)| key < k) {
                best = Some((key, i));
                std::mem::swap(&mut self.trial, &mut self.chosen);
            }
            if feasible >= ENOUGH_FEASIBLE {
                break;
            }
        }
        let Some((_, i)) = best else {
            return false;
        };
        let cand = self.candidates[i];
        let n = cand.coalition.count_ones() as usize;
        self.place(sol, t, cand, n);
        for s in &self.picked[cand.at..cand.at + n] {
            sol.stamp[s.agent] = new_stamp();
        }
        std::mem::swap(&mut sol.timing, &mut self.chosen);
        true
    }

    /// Puts `t` into the routes at the candidate's slots.
    fn place(&self, sol: &mut Solution, t: usize, cand: Candidate, n: usize) {
        for s in &self.picked[cand.at..cand.at + n] {
            sol.routes[s.agent].insert(s.index, t);
        }
        sol.coalition[t] = cand.coalition;
        sol.planned += 1;
    }

    /// Takes back [`Self::place`].
    fn unplace(&self, sol: &mut Solution, t: usize, cand: Candidate, n: usize) {
        for s in &self.picked[cand.at..cand.at + n] {
            sol.routes[s.agent].remove(s.index);
        }
        sol.coalition[t] = 0;
        sol.planned -= 1;
    }
}

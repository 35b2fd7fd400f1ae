//! The adaptive large-neighbourhood search (Ropke & Pisinger 2006) over complete plans.
//!
//! Each step takes a few related tasks out of a plan, puts them back with the
//! coalition-aware insertion and then tries every task still left out. Three chains of
//! plans take turns, each starting again at the end of its cycle:
//!
//! - chain 0 intensifies by record-to-record travel (Dueck 1993) from the best plan: a
//!   plan with the best plan's value is kept when its cost is within a threshold of
//!   the best one's, the threshold shrinking to nothing over the cycle;
//! - chain 1 explores by simulated annealing from the best plan, and may give up a
//!   task at a penalty. While the best plan leaves tasks out, it ranks plans of equal
//!   value by the energy they spend as well as by time ([`lean_cost`]), with a
//!   penalty of about one task's energy: an energy-limited plan can then pass
//!   through a plan with one task fewer that spends much less, and so reach one with
//!   a task more;
//! - chain 2 anneals the same way from a new plan built in random order each cycle:
//!   energy-limited cases have basins (which tasks are left out) that moves from the
//!   best plan rarely leave, and a fresh start lands in another.
//!
//! After each repair that leaves tasks out, the routes are also shortened at the same
//! tasks (2-opt and moves of single tasks, [`shorten`]) and the left-out tasks tried
//! again in the energy saved.
//!
//! The best plan is always ranked by the spec's order, value first, so no task is ever
//! traded for a shorter makespan in what is returned. Counts, not the clock, drive
//! everything here, so a single-threaded run replays exactly. Operators are drawn by
//! weights that follow how often they found better plans.

use crate::planner::improve::destroy::{Destroy, destroy, near, room_for};
use crate::planner::improve::insert::{Criterion, Inserter, clock_spacing};
use crate::planner::improve::shorten::shorten;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::planner::CancelToken;
use crate::planner::improve::solution::{Context, Found, Scheduler, Solution, new_stamp};
use crate::planner::model::{AgentSet, Model};
use crate::planner::rng::SplitMix64;
use crate::planner::search_state::{Root, TIME_EPS, VALUE_EPS};

/// Chains of plans taking turns: 0 intensifies from the best plan, 1 explores from
/// it, and [`FRESH`] explores from a new random plan each cycle.
const CHAINS: usize = 3;
const FRESH: usize = 2;
/// Steps of a chain's first cycle; each cycle is a quarter longer than the one
/// before, up to [`CYCLE_MAX`].
const CYCLE_FIRST: u64 = 250;
const CYCLE_MAX: u64 = 4000;
/// Record-to-record threshold of chain 0 at the start of a cycle, as a share of the
/// best plan's cost; it falls linearly to zero by the cycle's end.
const THRESHOLD: f64 = 0.03;
/// Start and end temperatures of the exploring chains' cycles, as shares of the best
/// plan's cost (the chain's: [`lean_cost`] or [`cost`]).
const T_START: f64 = 0.02;
const T_END: f64 = 0.0005;
/// The exploring chains' penalty for each unit of value given up, as a share of the
/// best plan's [`cost`] when it does every task.
const VALUE_PENALTY: f64 = 0.1;
/// The same as a share of its [`lean_cost`] when it leaves tasks out: on the thesis's
/// 100-task case about the energy one task takes (0.015 of 800 energy and 140 s).
/// Measured on that case at 100 ms, 0.1 (a plan with a task fewer almost never
/// accepted) left 15 % of seeds two tasks short of the 10 s plan, 0.015 one or two
/// in a hundred.
const LEAN_VALUE_PENALTY: f64 = 0.015;
/// Largest share of the planned tasks one step takes out (at least 2, at most 30).
const REMOVE_SHARE: f64 = 0.5;
const REMOVE_MAX: usize = 30;
/// Steps between updates of the operators' weights, and the update's reaction.
const SEGMENT: u64 = 100;
const REACTION: f64 = 0.2;
/// Scores of an operator pair for a new best plan, a better current one and an
/// accepted new one (Ropke & Pisinger's sigma 1-3).
const SCORE_BEST: f64 = 33.0;
const SCORE_BETTER: f64 = 9.0;
const SCORE_ACCEPTED: f64 = 13.0;
/// Weight of the agents' mean finishing time in the cost, so that moves which free
/// agents earlier count even while the makespan stays.
const FINISH_WEIGHT: f64 = 0.1;
/// Chance that a repair ranks its insertions with noise, and how much.
const NOISE_CHANCE: f64 = 0.3;
const NOISE: f64 = 0.25;

/// When the search must stop, checked between insertions: a single step on a large
/// model inserts many tasks, and building the first plan inserts them all.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Halt<'a> {
    /// The planning call's deadline.
    pub deadline: Instant,
    /// Set when any worker stops the search.
    pub stop: &'a AtomicBool,
    /// The caller's cancel token.
    pub cancel: &'a CancelToken,
}

impl Halt<'_> {
    /// Whether to stop now.
    pub fn now(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
            || self.cancel.is_cancelled()
            || Instant::now() >= self.deadline
    }
}

/// Operator weights with their scores in the running segment.
#[derive(Debug, Clone)]
struct Weights<const N: usize> {
    weight: [f64; N],
    score: [f64; N],
    uses: [u32; N],
}

impl<const N: usize> Weights<N> {
    fn new() -> Self {
        Weights {
            weight: [1.0; N],
            score: [0.0; N],
            uses: [0; N],
        }
    }

    /// An operator drawn in proportion to the weights.
    fn pick(&mut self, rng: &mut SplitMix64) -> usize {
        let total: f64 = self.weight.iter().sum();
        let mut u = rng.next_f64() * total;
        for (i, w) in self.weight.iter().enumerate() {
            if u < *w {
                self.uses[i] += 1;
                return i;
            }
            u -= w;
        }
        self.uses[N - 1] += 1;
        N - 1
    }

    fn reward(&mut self, i: usize, score: f64) {
        self.score[i] += score;
    }

    /// Moves each weight towards its mean score in the segment just ended.
    fn update(&mut self) {
        for i in 0..N {
            if self.uses[i] > 0 {
                let mean = self.score[i] / f64::from(self.uses[i]);
                self.weight[i] = ((1.0 - REACTION) * self.weight[i] + REACTION * mean).max(0.05);
            }
            self.score[i] = 0.0;
            self.uses[i] = 0;
        }
    }
}

/// The repair operators: what the insertion minimises, and whether the tasks taken
/// out go back cheapest first (greedy) or in random order.
const REPAIRS: [(Criterion, bool); 4] = [
    (Criterion::Time, true),
    (Criterion::Time, false),
    (Criterion::Distance, true),
    (Criterion::Distance, false),
];

/// One chain of plans.
#[derive(Debug, Clone)]
struct Chain {
    current: Solution,
    /// Steps of this chain so far, and where its running cycle started and how long
    /// it is.
    steps: u64,
    cycle_start: u64,
    cycle_len: u64,
}

impl Chain {
    fn new(start: Solution) -> Self {
        Chain {
            current: start,
            steps: 0,
            cycle_start: 0,
            cycle_len: CYCLE_FIRST,
        }
    }

    /// Starts a new, longer cycle from `best`.
    fn restart(&mut self, best: &Solution) {
        self.current = best.clone();
        self.cycle_start = self.steps;
        self.cycle_len = (self.cycle_len + self.cycle_len / 4).min(CYCLE_MAX);
    }

    /// Share of the running cycle done, 0 to 1.
    fn phase(&self) -> f64 {
        ((self.steps - self.cycle_start) as f64 / self.cycle_len.max(1) as f64).min(1.0)
    }
}

/// The search state of one improving thread.
pub(crate) struct Lns<'m> {
    model: &'m Model,
    roots: &'m [Root],
    ctx: Context<'m>,
    sched: Scheduler,
    inserter: Inserter,
    rng: SplitMix64,
    best: Solution,
    /// The best plan's (value, makespan) as the tree search computes them.
    best_score: Option<(f64, f64)>,
    /// Chain 0 intensifies, chain 1 explores.
    chains: [Chain; CHAINS],
    destroys: Weights<7>,
    repairs: Weights<4>,
    steps: u64,
    pool: Vec<usize>,
    /// Scratch space of [`shorten`], and the routes [`Lns::shorter`] may put back.
    path: Vec<usize>,
    undo: Vec<(usize, Vec<usize>, u64)>,
    halt: Halt<'m>,
}

impl<'m> Lns<'m> {
    /// A search over plans of `model` from `roots`, seeded with `seed`, that stops
    /// inserting when `halt` says so.
    pub fn new(model: &'m Model, roots: &'m [Root], seed: u64, halt: Halt<'m>) -> Self {
        let ctx = Context::new(model, roots, 0, &|| halt.now());
        let empty = Solution::empty(&ctx);
        Lns {
            model,
            roots,
            ctx,
            sched: Scheduler::default(),
            inserter: Inserter::until(halt.deadline),
            rng: SplitMix64::new(seed),
            best: empty.clone(),
            best_score: None,
            chains: [
                Chain::new(empty.clone()),
                Chain::new(empty.clone()),
                Chain::new(empty),
            ],
            destroys: Weights::new(),
            repairs: Weights::new(),
            steps: 0,
            pool: Vec::new(),
            path: Vec::new(),
            undo: Vec::new(),
            halt,
        }
    }

    /// Deterministic work done so far (tasks timed by the forward pass).
    pub fn work(&self) -> u64 {
        self.sched.work
    }

    /// Whether the search holds a plan yet.
    pub fn started(&self) -> bool {
        self.best_score.is_some()
    }

    /// Takes `found` as the best plan when it beats the best so far.
    pub fn adopt(&mut self, found: &Found) {
        if !better(found.value, found.makespan, self.best_score) {
            return;
        }
        if found.root != self.ctx.root_index {
            let halt = self.halt;
            self.ctx = Context::new(self.model, self.roots, found.root, &|| halt.now());
            // What the inserter remembers of routes holds for one root only.
            self.inserter = Inserter::until(halt.deadline);
        }
        let sol = self.ctx.solution(&found.steps, &mut self.sched);
        self.best_score = Some((found.value, found.makespan));
        self.set_best(sol);
    }

    /// Builds a first plan by inserting every task in turn, nearest to the team
    /// first, which keeps sequential insertion close to a nearest-neighbour tour.
    pub fn construct(&mut self) -> Option<Found> {
        let mut sol = Solution::empty(&self.ctx);
        let mut order = self.ctx.plannable.clone();
        let model = self.model;
        let timelines = &self.ctx.root.timelines;
        let near = |t: usize| {
            let at = model.tasks[t].position;
            (timelines.iter())
                .map(|tl| tl.pos.distance(at))
                .fold(f64::INFINITY, f64::min)
        };
        order.sort_by(|&a, &b| near(a).total_cmp(&near(b)).then(a.cmp(&b)));
        self.fill(&mut sol, &order, Criterion::Time, 0.0);
        self.consider_best(sol)
    }

    /// One step of the search; returns a new best plan when it found one.
    pub fn step(&mut self) -> Option<Found> {
        self.steps += 1;
        if self.steps.is_multiple_of(SEGMENT) {
            self.destroys.update();
            self.repairs.update();
        }
        let k = (self.steps % CHAINS as u64) as usize;
        self.chains[k].steps += 1;
        if self.chains[k].phase() >= 1.0 {
            let start = if k == FRESH {
                self.fresh_start()
            } else {
                self.best.clone()
            };
            self.chains[k].restart(&start);
        }
        let d = self.destroys.pick(&mut self.rng);
        let r = self.repairs.pick(&mut self.rng);
        let (criterion, greedy) = REPAIRS[r];
        let noise = if self.rng.next_f64() < NOISE_CHANCE {
            NOISE
        } else {
            0.0
        };
        let mut cand = self.chains[k].current.clone();
        let q_max = ((cand.planned as f64 * REMOVE_SHARE) as usize)
            .clamp(2, REMOVE_MAX)
            .min(cand.planned);
        let q = 1 + self.rng.below(q_max.max(1));
        let room = match Destroy::ALL[d] {
            Destroy::Room => room_for(&self.ctx, &cand, &mut self.rng),
            _ => None,
        };
        let removed = match room {
            Some(u) => near(&self.ctx, &mut cand, u, q, &mut self.rng),
            None => destroy(&self.ctx, &mut cand, Destroy::ALL[d], q, &mut self.rng),
        };
        self.retime(&mut cand);
        if let Some(u) = room {
            // The left-out task goes in first, into the room just made.
            self.fill(&mut cand, &[u], criterion, noise);
        }
        self.repair(&mut cand, &removed, criterion, greedy, noise);
        if cand.planned < self.ctx.plannable.len() {
            // Room for a left-out task, by travelling less at the same tasks.
            if let Some(mut alt) = self.shorter(&cand) {
                self.fill_left_out(&mut alt, Criterion::Distance, 0.0);
                let gained = alt.timing.value > cand.timing.value + VALUE_EPS;
                // The exploring chains rank by energy too while tasks are left out,
                // and take the reordered plan of the same value as it is: keeping it
                // only when its [`lean_cost`] is no higher made thesis-24's 100 ms
                // plans 0.5 % longer (150 seeds) and gained no task on thesis-100.
                let kept = k != 0
                    && self.best_leaves_tasks_out()
                    && alt.timing.value >= cand.timing.value - VALUE_EPS;
                if gained || kept {
                    cand = alt;
                }
            }
        }
        let found = self.consider_best(cand.clone());
        let score = match (&found, k) {
            (Some(_), _) => SCORE_BEST,
            (None, 0) => self.accept_record(cand),
            (None, _) => self.accept_annealing(k, cand),
        };
        self.destroys.reward(d, score);
        self.repairs.reward(r, score);
        found
    }

    /// Whether the best plan leaves out a task that could be planned.
    fn best_leaves_tasks_out(&self) -> bool {
        self.best.planned < self.ctx.plannable.len()
    }

    /// Record-to-record acceptance by chain 0; the score, 0 if rejected or the same.
    fn accept_record(&mut self, cand: Solution) -> f64 {
        let chain = &self.chains[0];
        if cand.timing.value < self.best.timing.value - VALUE_EPS {
            return 0.0;
        }
        let threshold = THRESHOLD * (1.0 - chain.phase());
        if cost(&cand) > cost(&self.best) * (1.0 + threshold) + TIME_EPS {
            return 0.0;
        }
        let score = novelty(&chain.current, &cand, 0.0);
        self.chains[0].current = cand;
        score
    }

    /// A new plan by insertion in random order, with noise: where the fresh chain
    /// starts each cycle, away from the best plan's basin.
    fn fresh_start(&mut self) -> Solution {
        let mut sol = Solution::empty(&self.ctx);
        let mut order = self.ctx.plannable.clone();
        shuffle(&mut order, &mut self.rng);
        self.fill(&mut sol, &order, Criterion::Time, NOISE);
        sol
    }

    /// Annealing acceptance by chain `k`, with a penalty per unit of value given up.
    fn accept_annealing(&mut self, k: usize, cand: Solution) -> f64 {
        let chain = &self.chains[k];
        // Energy is worth saving only while the best plan leaves tasks out.
        let lean = self.best_leaves_tasks_out();
        let penalty = if lean {
            LEAN_VALUE_PENALTY
        } else {
            VALUE_PENALTY
        };
        let c = |s: &Solution| {
            if lean {
                lean_cost(&self.ctx, s)
            } else {
                cost(s)
            }
        };
        let scale = c(&self.best).max(1e-9);
        let lost = (chain.current.timing.value - cand.timing.value).max(0.0);
        let delta = c(&cand) - c(&chain.current) + penalty * scale * lost;
        let temperature = scale * T_START * (T_END / T_START).powf(chain.phase());
        let gained = cand.timing.value > chain.current.timing.value + VALUE_EPS;
        if !gained && delta > TIME_EPS && self.rng.next_f64() >= (-delta / temperature).exp() {
            return 0.0;
        }
        let score = novelty(&chain.current, &cand, delta);
        self.chains[k].current = cand;
        score
    }

    /// Recomputes `sol`'s times after tasks were taken out (which keeps it feasible:
    /// by the triangle inequality no route gets longer) or after routes that were
    /// timed before were put back.
    fn retime(&mut self, sol: &mut Solution) {
        let ok = self.sched.run(
            &self.ctx,
            &sol.routes,
            &sol.coalition,
            sol.planned,
            &mut sol.timing,
        );
        debug_assert!(
            ok,
            "taking tasks out or putting routes back keeps a plan feasible"
        );
    }

    /// Puts `removed` back (cheapest first when `greedy`, else in random order), then
    /// tries every task still left out, in random order.
    fn repair(
        &mut self,
        sol: &mut Solution,
        removed: &[usize],
        criterion: Criterion,
        greedy: bool,
        noise: f64,
    ) {
        if greedy {
            self.put_back_cheapest_first(sol, removed, criterion, noise);
        } else {
            let mut order = removed.to_vec();
            shuffle(&mut order, &mut self.rng);
            self.fill(sol, &order, criterion, noise);
        }
        self.fill_left_out(sol, criterion, noise);
    }

    /// Tries every task `sol` leaves out, in random order.
    fn fill_left_out(&mut self, sol: &mut Solution, criterion: Criterion, noise: f64) {
        self.pool.clear();
        self.pool.extend(
            (self.ctx.plannable.iter())
                .copied()
                .filter(|&t| sol.coalition[t] == 0),
        );
        let mut pool = std::mem::take(&mut self.pool);
        shuffle(&mut pool, &mut self.rng);
        self.fill(sol, &pool, criterion, noise);
        self.pool = pool;
    }

    /// `sol` with routes reordered to travel less where the other routes still allow
    /// it, or `None` when no new order was kept. A route that gets shorter can make a
    /// coalition partner's longer (it follows the new order), so the plan as a whole
    /// need not travel less: the caller compares. Each route in turn is shortened and timed with
    /// the others, and put back when the new order clashes with them (coalition
    /// members meeting their tasks in orders that wait on each other, a prerequisite
    /// moved after its dependant). Shortening every route at once and timing them
    /// together was tried: on the thesis's 24-task case it made the 100 ms plans 2 %
    /// longer (mean of 50 seeds), and it gained no tasks on the 100-task case.
    pub(super) fn shorter(&mut self, sol: &Solution) -> Option<Solution> {
        let mut alt = sol.clone();
        let (mut any, mut stale) = (false, false);
        for m in 0..alt.routes.len() {
            self.undo.clear();
            self.reorder(&mut alt, m);
            if self.undo.is_empty() {
                continue;
            }
            if self.timed(&mut alt) {
                (any, stale) = (true, false);
            } else {
                self.put_back(&mut alt);
                stale = true;
            }
        }
        if !any {
            return None;
        }
        if stale {
            self.retime(&mut alt);
        }
        Some(alt)
    }

    /// Shortens agent `m`'s route in `sol` and has the other members of its tasks
    /// follow its new order, keeping each changed route's old order and stamp in
    /// `undo`.
    fn reorder(&mut self, sol: &mut Solution, m: usize) {
        if !shorten(&self.ctx, m, &sol.routes[m], &mut self.path) {
            return;
        }
        let old = std::mem::replace(&mut sol.routes[m], self.path[1..].to_vec());
        self.undo.push((m, old, sol.stamp[m]));
        sol.stamp[m] = new_stamp();
        let bit: AgentSet = 1 << m;
        for p in (0..sol.routes.len()).filter(|&p| p != m) {
            let shared: Vec<usize> = (sol.routes[p].iter().enumerate())
                .filter(|&(_, &t)| sol.coalition[t] & bit != 0)
                .map(|(i, _)| i)
                .collect();
            if shared.len() < 2 {
                continue;
            }
            let p_bit: AgentSet = 1 << p;
            let lead = (sol.routes[m].iter().copied()).filter(|&t| sol.coalition[t] & p_bit != 0);
            let order: Vec<usize> = lead.collect();
            debug_assert_eq!(shared.len(), order.len(), "both hold the tasks of m and p");
            if shared
                .iter()
                .zip(&order)
                .all(|(&i, &t)| sol.routes[p][i] == t)
            {
                continue;
            }
            self.undo.push((p, sol.routes[p].clone(), sol.stamp[p]));
            for (&i, &t) in shared.iter().zip(&order) {
                sol.routes[p][i] = t;
            }
            sol.stamp[p] = new_stamp();
        }
    }

    /// Puts back the routes kept in `undo`, with their stamps (times are then
    /// stale).
    fn put_back(&mut self, sol: &mut Solution) {
        for (m, route, stamp) in self.undo.drain(..).rev() {
            sol.routes[m] = route;
            sol.stamp[m] = stamp;
        }
    }

    /// Times `sol` by the forward pass; whether its routes can be done.
    fn timed(&mut self, sol: &mut Solution) -> bool {
        self.sched.run(
            &self.ctx,
            &sol.routes,
            &sol.coalition,
            sol.planned,
            &mut sol.timing,
        )
    }

    /// Inserts the tasks of `removed` cheapest first: ranked once by their best
    /// insertion's estimated cost per unit of value before any goes in. Ranking again
    /// after each insertion chooses a little better per step but costs more than that
    /// gains in the same time.
    fn put_back_cheapest_first(
        &mut self,
        sol: &mut Solution,
        removed: &[usize],
        criterion: Criterion,
        noise: f64,
    ) {
        let mut keyed: Vec<(f64, usize)> = Vec::with_capacity(removed.len());
        for &t in removed {
            if self.halt.now() {
                return;
            }
            let key = self.inserter.estimate(&self.ctx, sol, t, criterion);
            keyed.push((key.unwrap_or(f64::INFINITY) / self.model.tasks[t].value, t));
        }
        keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let order: Vec<usize> = keyed.into_iter().map(|(_, t)| t).collect();
        self.fill(sol, &order, criterion, noise);
    }

    /// Inserts each task of `order` that fits; repeats while some task waits for a
    /// prerequisite inserted later in the same pass.
    fn fill(&mut self, sol: &mut Solution, order: &[usize], criterion: Criterion, noise: f64) {
        let mut waiting = true;
        let mut passes = 0;
        let check_every = clock_spacing(&self.ctx);
        let mut tried = 0u64;
        while waiting && passes < 4 {
            waiting = false;
            let mut inserted = false;
            for &t in order {
                if sol.coalition[t] != 0 {
                    continue;
                }
                if tried.is_multiple_of(check_every) && self.halt.now() {
                    return;
                }
                tried += 1;
                if !sol.prerequisites_met(&self.ctx, t) {
                    waiting = true;
                    continue;
                }
                inserted |= self.inserter.insert(
                    &self.ctx,
                    &mut self.sched,
                    sol,
                    t,
                    criterion,
                    noise,
                    &mut self.rng,
                );
            }
            waiting &= inserted;
            passes += 1;
        }
    }

    /// Makes `sol` the best plan; the chain that intensifies starts again from it.
    fn set_best(&mut self, sol: Solution) {
        self.best = sol;
        let best = self.best.clone();
        self.chains[0].restart(&best);
        for k in 1..self.chains.len() {
            if self.chains[k].current.planned == 0 {
                self.chains[k].restart(&best);
            }
        }
    }

    /// Keeps `sol` as the best plan when it replays and beats it.
    fn consider_best(&mut self, sol: Solution) -> Option<Found> {
        if !better(sol.timing.value, sol.timing.makespan, self.best_score) {
            return None;
        }
        let found = self.ctx.found(&sol)?;
        if !better(found.value, found.makespan, self.best_score) {
            return None;
        }
        self.best_score = Some((found.value, found.makespan));
        self.set_best(sol);
        Some(found)
    }
}

/// The score of accepting `cand` over `current` (`delta`: the change in the chain's
/// cost): better, new, or most likely the same plan again, which teaches nothing
/// about the operators.
fn novelty(current: &Solution, cand: &Solution, delta: f64) -> f64 {
    let (c, was) = (cost(cand), cost(current));
    if cand.timing.value > current.timing.value + VALUE_EPS || c < was - TIME_EPS && delta <= 0.0 {
        SCORE_BETTER
    } else if (c - was).abs() > TIME_EPS || cand.timing.value < current.timing.value - VALUE_EPS {
        SCORE_ACCEPTED
    } else {
        0.0
    }
}

/// The cost minimised between plans of equal value: the makespan, plus a little of
/// the agents' mean finishing time.
fn cost(sol: &Solution) -> f64 {
    let free = &sol.timing.free_at;
    let mean = free.iter().sum::<f64>() / free.len().max(1) as f64;
    sol.timing.makespan + FINISH_WEIGHT * mean
}

/// The cost the exploring chains minimise between plans of equal value while the best
/// plan leaves tasks out: the energy the plan spends (in the scenario's units) plus
/// [`cost`]. On an energy-limited case
/// the energy a plan leaves is room for more tasks, and a plan that gives up a task
/// for much less energy is then a good way to a plan with one more.
fn lean_cost(ctx: &Context<'_>, sol: &Solution) -> f64 {
    let spent: f64 = (ctx.root.timelines.iter().zip(&sol.timing.energy_left))
        .map(|(tl, left)| tl.energy_left - left)
        .sum();
    spent + cost(sol)
}

/// Fisher-Yates.
fn shuffle(items: &mut [usize], rng: &mut SplitMix64) {
    for i in 0..items.len() {
        let j = i + rng.below(items.len() - i);
        items.swap(i, j);
    }
}

/// The spec's order without the rescue (fixed by the root): value, then makespan.
pub(crate) fn better(value: f64, makespan: f64, than: Option<(f64, f64)>) -> bool {
    match than {
        None => true,
        Some((bv, bm)) => {
            value > bv + VALUE_EPS || (value >= bv - VALUE_EPS && makespan < bm - TIME_EPS)
        }
    }
}

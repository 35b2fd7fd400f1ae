//! The anytime, design-to-time search (thesis 3.3.2) and its workers.
//!
//! Worker 0 runs the thesis's best-first search as a depth-first walk with children in
//! increasing g(n) (thesis Figure 3.2: children grouped at the front of the queue in
//! f order, with f = g), widened step by step as time allows (the iterative widening
//! the thesis lists as future work). The other workers make randomised dives - the
//! thesis's random node selection - at a wider branching factor. All share the best
//! plan so far and prune every node whose optimistic bound cannot beat it, so a
//! finished walk proves the plan optimal for its width. With one worker, dives are
//! interleaved into the walk so the seed still matters and the run stays reproducible.
//! The walk also runs bursts of the improvement phase (`crate::improve`) between its
//! slices, counted in expansions.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Instant;

use super::CancelToken;
use super::improve::{Improvement, Improver};
use super::model::{AgentSet, Model};
use super::rng::SplitMix64;
use super::search_state::{Child, Root, SearchState, TIME_EPS, VALUE_EPS};

/// Expansions between clock and cancel checks: keeps the time limit within well
/// under a millisecond even on the 100-task case.
const CHECK_EVERY: u64 = 16;
/// Expansions between reads of the shared best plan.
const SYNC_EVERY: u64 = 256;
/// With one worker: walk expansions between bursts of dives, and a burst's length.
const WALK_SLICE: u64 = 4096;
const DIVE_BURST: u64 = 1024;
/// The clock is read every `CHECK_SIZE / (tasks x agents)` expansions (at most
/// [`CHECK_EVERY`]): an expansion's cost grows with both.
const CHECK_SIZE: u64 = 6400;
/// Walk expansions between improvement bursts are
/// `IMPROVE_SLICE_SIZE / (tasks x agents)` (at most [`WALK_SLICE`]), and a burst does
/// `slice x tasks x agents / IMPROVE_WORK_RATIO` tasks' worth of forward passes. That
/// gives the improvement phase about two thirds of the time on the 24-task case and
/// more on larger ones, where a walk slice finds less.
const IMPROVE_SLICE_SIZE: u64 = 96 * 1024;
const IMPROVE_WORK_RATIO: u64 = 2;
/// Mixed into the seed of the improver, so it does not mirror the dives' choices.
const IMPROVER_SEED: u64 = 0x1A5C_0FFE_E5EE_D000;

/// The best plan found so far.
#[derive(Debug, Clone, Default)]
pub(crate) struct Incumbent {
    pub value: f64,
    pub makespan: f64,
    pub root: usize,
    pub steps: Vec<(usize, AgentSet)>,
    /// Bumped on every improvement.
    pub version: u64,
}

/// State shared by the workers of one planning call.
pub(crate) struct Shared<'a> {
    pub model: &'a Model,
    pub roots: &'a [Root],
    pub deadline: Instant,
    pub cancel: &'a CancelToken,
    pub max_expansions: Option<u64>,
    pub stop: AtomicBool,
    pub expansions: AtomicU64,
    pub partial_plans: AtomicU64,
    pub best: Mutex<Option<Incumbent>>,
    pub improved: Condvar,
    /// Widest branching factor whose walk finished.
    pub widest_done: AtomicUsize,
    /// Branching factor the walk is at now.
    pub width_now: AtomicUsize,
    pub exhausted: AtomicBool,
    pub running: AtomicUsize,
    /// When the planning call started.
    pub started: Instant,
    /// Every improvement of `best`, in order (see `Shared::offer`).
    pub history: Mutex<Vec<Improvement>>,
}

fn better(value: f64, makespan: f64, than: Option<(f64, f64)>) -> bool {
    match than {
        None => true,
        Some((bv, bm)) => {
            value > bv + VALUE_EPS || (value >= bv - VALUE_EPS && makespan < bm - TIME_EPS)
        }
    }
}

/// One search thread.
pub(crate) struct Worker<'s, 'a> {
    shared: &'s Shared<'a>,
    rng: SplitMix64,
    best: Option<(f64, f64)>,
    /// The shared best plan as last read: dives restart from a prefix of it.
    best_plan: Option<(usize, Vec<(usize, AgentSet)>)>,
    seen_version: u64,
    expansions: u64,
    unflushed: u64,
    partial_plans: u64,
    interleave: bool,
    max_width: usize,
    levels: Vec<Vec<Child>>,
    dive_children: Vec<Child>,
    /// Expansions between clock checks: fewer on a large model, whose expansions are
    /// slow, so the time limit holds whatever the team.
    check_every: u64,
    /// The improvement phase, run in bursts between slices of the walk (beside the
    /// improver's own thread when there are two or more).
    improver: Option<Improver<'s>>,
    /// Expansion count of the next improvement burst, and the bursts' spacing and work.
    improve_at: u64,
    improve_slice: u64,
    improve_work: u64,
}

impl<'s, 'a> Worker<'s, 'a> {
    /// A worker; `interleave` mixes dives into the walk (single-worker mode), and no
    /// dive branches wider than `max_width`.
    pub fn new(shared: &'s Shared<'a>, seed: u64, interleave: bool, max_width: usize) -> Self {
        let size = (shared.model.tasks.len() * shared.model.agents.len()).max(1) as u64;
        let improve_slice = (IMPROVE_SLICE_SIZE / size).clamp(1, WALK_SLICE);
        Worker {
            shared,
            rng: SplitMix64::new(seed),
            best: None,
            best_plan: None,
            seen_version: 0,
            expansions: 0,
            unflushed: 0,
            partial_plans: 0,
            interleave,
            max_width: max_width.max(1),
            levels: Vec::new(),
            dive_children: Vec::new(),
            check_every: (CHECK_SIZE / size).clamp(1, CHECK_EVERY),
            // Built on first use: only the walk runs improvement bursts.
            improver: Some(Improver::new(shared, seed ^ IMPROVER_SEED)),
            improve_at: improve_slice / 4,
            improve_slice,
            improve_work: improve_slice.saturating_mul(size) / IMPROVE_WORK_RATIO,
        }
    }

    /// Walks each width in turn until time is up or the last width is exhausted.
    pub fn run_walk(mut self, widths: &[usize]) {
        for (k, &w) in widths.iter().enumerate() {
            self.shared.width_now.store(w, Ordering::Relaxed);
            let finished = (0..self.shared.roots.len()).all(|r| self.walk(r, w));
            if !finished {
                break;
            }
            self.shared.widest_done.store(w, Ordering::Relaxed);
            if k + 1 == widths.len() {
                self.shared.exhausted.store(true, Ordering::Relaxed);
                self.shared.stop.store(true, Ordering::Relaxed);
            }
        }
    }

    /// Dives until time is up; the width follows the walk's, doubled.
    pub fn run_dives(mut self) {
        loop {
            let now = self.shared.width_now.load(Ordering::Relaxed);
            if self.dive(self.dive_width(now)) {
                break;
            }
        }
    }

    fn flush(&mut self) {
        self.shared
            .expansions
            .fetch_add(self.unflushed, Ordering::Relaxed);
        self.unflushed = 0;
    }

    /// Counts an expansion; true when the search must stop.
    fn tick(&mut self) -> bool {
        self.expansions += 1;
        self.unflushed += 1;
        if !self.expansions.is_multiple_of(self.check_every) {
            return false;
        }
        self.flush();
        if self
            .expansions
            .is_multiple_of(self.check_every * (SYNC_EVERY / CHECK_EVERY))
        {
            self.sync_best();
        }
        let s = self.shared;
        let over_budget = s
            .max_expansions
            .is_some_and(|m| s.expansions.load(Ordering::Relaxed) >= m);
        if over_budget || s.cancel.is_cancelled() || Instant::now() >= s.deadline {
            s.stop.store(true, Ordering::Relaxed);
        }
        s.stop.load(Ordering::Relaxed)
    }

    fn sync_best(&mut self) {
        let Ok(guard) = self.shared.best.lock() else {
            return;
        };
        let Some(b) = guard.as_ref() else { return };
        if better(b.value, b.makespan, self.best) {
            self.best = Some((b.value, b.makespan));
        }
        if b.version != self.seen_version {
            self.seen_version = b.version;
            self.best_plan = Some((b.root, b.steps.clone()));
        }
    }

    /// Every partial plan is a candidate (thesis Figure 3.3).
    fn consider(&mut self, state: &SearchState<'_>, root: usize) {
        let (v, m) = (state.value(), state.makespan());
        if !better(v, m, self.best) {
            return;
        }
        self.best = Some((v, m));
        self.shared.offer(v, m, root, || state.step_list());
    }

    /// True when no completion of `state` can beat the best plan so far.
    fn hopeless(&self, state: &SearchState<'_>) -> bool {
        let Some((bv, bm)) = self.best else {
            return false;
        };
        let (ub, lb) = state.bound();
        ub < bv - VALUE_EPS || (ub <= bv + VALUE_EPS && lb >= bm - TIME_EPS)
    }

    /// [`Self::hopeless`], counting a pruned branch as a partial plan that ended.
    fn prune(&mut self, state: &SearchState<'_>) -> bool {
        let hopeless = self.hopeless(state);
        self.partial_plans += u64::from(hopeless);
        hopeless
    }

    /// Depth-first walk of the whole tree at `width` under `root`; false if stopped.
    fn walk(&mut self, root: usize, width: usize) -> bool {
        let shared = self.shared;
        let mut state = SearchState::new(shared.model, &shared.roots[root]);
        self.consider(&state, root);
        if self.prune(&state) {
            return true;
        }
        let mut next: Vec<usize> = Vec::with_capacity(shared.model.tasks.len() + 1);
        // Compiling a large model may have used the whole budget already.
        if Instant::now() >= shared.deadline {
            shared.stop.store(true, Ordering::Relaxed);
            return false;
        }
        if !self.expand(&mut state, 0, width) {
            return !shared.stop.load(Ordering::Relaxed);
        }
        next.push(0);
        while let Some(&i) = next.last() {
            let depth = next.len() - 1;
            if i >= self.levels[depth].len() {
                next.pop();
                state.undo();
                continue;
            }
            next[depth] += 1;
            state.apply(self.levels[depth][i]);
            self.consider(&state, root);
            if self.prune(&state) {
                state.undo();
                continue;
            }
            if self.expand(&mut state, depth + 1, width) {
                next.push(0);
            } else if shared.stop.load(Ordering::Relaxed) {
                return false;
            } else {
                state.undo();
            }
            if self.interleave
                && self.expansions.is_multiple_of(WALK_SLICE)
                && self.dive_burst(width)
            {
                return false;
            }
            if self.expansions >= self.improve_at && self.improve_burst() {
                return false;
            }
        }
        true
    }

    /// Children of `state` into level `depth`; false when it has none or time is up.
    fn expand(&mut self, state: &mut SearchState<'_>, depth: usize, width: usize) -> bool {
        if self.levels.len() <= depth {
            self.levels.resize_with(depth + 1, Vec::new);
        }
        state.children(width, &mut self.levels[depth]);
        if self.tick() {
            return false;
        }
        if self.levels[depth].is_empty() {
            self.partial_plans += 1;
            return false;
        }
        true
    }

    /// A burst of dives inside the walk; true when the search must stop.
    fn dive_burst(&mut self, width: usize) -> bool {
        let until = self.expansions + DIVE_BURST;
        // Bounded by dives too, since a pruned dive expands nothing.
        for _ in 0..DIVE_BURST {
            if self.expansions >= until {
                break;
            }
            if self.dive(self.dive_width(width)) {
                return true;
            }
        }
        false
    }

    /// A burst of the improvement phase inside the walk; true when the search must
    /// stop.
    fn improve_burst(&mut self) -> bool {
        let Some(improver) = self.improver.as_mut() else {
            return false;
        };
        // Work, not time, bounds the burst: the run stays reproducible.
        let stop = improver.burst(self.shared, u64::MAX, self.improve_work);
        self.improve_at = self.expansions + self.improve_slice;
        stop
    }

    /// Dives look a little wider than the walk, within the budget's branching factor.
    fn dive_width(&self, walk_width: usize) -> usize {
        walk_width.saturating_mul(2).max(2).min(self.max_width)
    }

    /// One randomised dive from a random root to a leaf; true when the search must stop.
    fn dive(&mut self, width: usize) -> bool {
        let shared = self.shared;
        // A dive pruned at its root expands nothing, so the stop flag is read here
        // too: otherwise a worker could dive forever once the walk has finished.
        if shared.stop.load(Ordering::Relaxed) || Instant::now() >= shared.deadline {
            shared.stop.store(true, Ordering::Relaxed);
            return true;
        }
        // Half the dives restart from a random prefix of the best plan so far, so the
        // random search also works near the best plan instead of only from the root.
        let restart = match &self.best_plan {
            Some((root, steps)) if !steps.is_empty() && self.rng.next_f64() < 0.5 => {
                Some((*root, steps[..self.rng.below(steps.len())].to_vec()))
            }
            _ => None,
        };
        let (root, prefix) =
            restart.unwrap_or_else(|| (self.rng.below(shared.roots.len()), Vec::new()));
        let mut state = SearchState::new(shared.model, &shared.roots[root]);
        for (t, c) in prefix {
            match state.step(t, c) {
                Some(child) => state.apply(child),
                None => break,
            }
        }
        let mut children = std::mem::take(&mut self.dive_children);
        let stop = loop {
            self.consider(&state, root);
            if self.prune(&state) {
                break false;
            }
            state.children(width, &mut children);
            if self.tick() {
                break true;
            }
            if children.is_empty() {
                self.partial_plans += 1;
                break false;
            }
            // Biased towards the low-g end (u^2), so dives stay near the heuristic
            // but still reach every child.
            let u = self.rng.next_f64();
            let k = ((u * u) * children.len() as f64) as usize;
            state.apply(children[k.min(children.len() - 1)]);
        };
        self.dive_children = children;
        stop
    }
}

impl Drop for Worker<'_, '_> {
    /// Hands in the counts and signs off, even when the worker unwinds, so the caller
    /// waiting in `report_improvements` never waits for a worker that is gone.
    fn drop(&mut self) {
        self.flush();
        self.shared
            .partial_plans
            .fetch_add(self.partial_plans, Ordering::Relaxed);
        self.shared.running.fetch_sub(1, Ordering::AcqRel);
        self.shared.improved.notify_all();
    }
}

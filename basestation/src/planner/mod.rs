//! The design-to-time team planner of Ransan (2006), chapter 3: pure, synchronous
//! algorithms with no async runtime, so every part runs in a unit test.
//!
//! - [`scenario`]: the scenario file format (TOML or JSON) and its validation.
//! - [`builtin`]: the thesis's scenarios and a generator for more of the same kind.
//! - [`model`]: the compiled model the search works on.
//! - `anytime_search` and `search_state`: the anytime search (thesis 3.3.2) and the
//!   partial plan it grows and shrinks.
//! - `emergency`: emergency mode, the rescuer fixed at the root (thesis 4.2.4).
//! - [`plan`]: the plan output format and its score; [`validate`] checks any plan.
//! - [`expected_state`]: the scenario as it stands part-way through a plan, to
//!   re-plan from.
//! - `improve`: the large-neighbourhood improvement of complete plans, run beside the
//!   tree search and sharing its incumbent.
//! - [`plot`]: the map and Gantt chart of a plan as SVG; [`plot_quality`] draws the
//!   best plan's quality against planning time.
//! - [`random_team`]: teams and task sets of any size for tests and benchmarks.
//! - [`rng`]: the seeded generator behind the dives and the scenario generator.
//!
//! This file holds the library API: [`Planner::plan`] plans a scenario (from its
//! `[state]`) within a [`Budget`]. It is synchronous on purpose: the executive runs it
//! on a blocking task. The calling thread only waits and reports improvements; the
//! search runs on `threads` worker threads.

mod anytime_search;
pub mod builtin;
mod emergency;
pub mod expected_state;
mod improve;
pub mod model;
pub mod plan;
pub mod plot;
pub mod plot_quality;
pub mod random_team;
pub mod rng;
pub mod scenario;
mod search_state;
pub mod validate;

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use self::anytime_search::{Incumbent, Shared, Worker};
pub use self::improve::Improvement;
use self::model::{Model, ModelError};
use self::plan::{Plan, SearchStats, build_plan};
use self::scenario::{Scenario, ScenarioError};
use self::search_state::Root;

/// How wide the search may branch (thesis 3.3.2, branching factor control).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Branching {
    /// Only the B closest applicable tasks per agent, as in the thesis.
    Fixed(usize),
    /// Start at 1 and widen as time allows, up to `max` (thesis 3.3.2, future work).
    Widening {
        /// Widest branching factor; `usize::MAX` means every task.
        max: usize,
    },
}

/// What a planning call may spend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Wall time, counted from the call; the best plan so far is returned when it is
    /// up. Any value works: one past the clock's range means no limit.
    pub time_limit: Duration,
    /// Branching factor control.
    pub branching: Branching,
    /// Seed of the randomised dives.
    pub seed: u64,
    /// Worker threads: 0 counts as 1, and more than [`THREADS_PER_CPU`] per available
    /// CPU count as that many.
    pub threads: usize,
    /// Optional cap on expansions: with one thread the result is then reproducible
    /// bit for bit whatever the machine's speed.
    pub max_expansions: Option<u64>,
}

impl Default for Budget {
    fn default() -> Self {
        Budget {
            time_limit: Duration::from_secs(1),
            branching: Branching::Widening { max: usize::MAX },
            seed: 0,
            threads: 2,
            max_expansions: None,
        }
    }
}

/// Cancels a planning call from another thread; the best plan so far is returned.
#[derive(Debug, Clone, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token that is not cancelled.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the search to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether [`Self::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// The result of a planning call.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutcome {
    /// The best plan found.
    pub plan: Plan,
    /// Help requests nobody can serve, as messages for the operator.
    pub warnings: Vec<String>,
}

/// Why planning could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The scenario breaks the model's rules.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The scenario does not fit the model.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A budget value is unusable.
    #[error("invalid planning budget: {0}")]
    Budget(BudgetError),
}

/// A [`Budget`] value the search cannot work with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BudgetError {
    /// `Branching::Fixed(0)`.
    #[error("the branching factor must be at least 1")]
    ZeroBranching,
    /// `Branching::Widening { max: 0 }`.
    #[error("the widest branching factor must be at least 1")]
    ZeroWidest,
}

/// The team planner.
#[derive(Debug, Clone, Copy, Default)]
pub struct Planner;

impl Planner {
    /// Plans `scenario` from its `[state]` within `budget`, calling `on_improve` on the
    /// calling thread each time a better plan is found.
    pub fn plan(
        scenario: &Scenario,
        budget: &Budget,
        cancel: &CancelToken,
        on_improve: impl FnMut(&Plan),
    ) -> Result<PlanOutcome, PlanError> {
        Self::plan_with_history(scenario, budget, cancel, on_improve).map(|(o, _)| o)
    }

    /// [`Self::plan`], also returning every improvement of the best plan in order (the
    /// data of a quality-against-time plot).
    pub fn plan_with_history(
        scenario: &Scenario,
        budget: &Budget,
        cancel: &CancelToken,
        on_improve: impl FnMut(&Plan),
    ) -> Result<(PlanOutcome, Vec<Improvement>), PlanError> {
        // The time limit covers checking and compiling the scenario too: compiling
        // stops enumerating coalitions when it is up.
        let started = Instant::now();
        scenario.validate(&format!("scenario \"{}\"", scenario.name))?;
        let model = Model::new_until(scenario, deadline(started, budget.time_limit))?;
        plan_from(&model, budget, cancel, on_improve, started)
    }

    /// Plans an already compiled model.
    pub fn plan_model(
        model: &Model,
        budget: &Budget,
        cancel: &CancelToken,
        on_improve: impl FnMut(&Plan),
    ) -> Result<PlanOutcome, PlanError> {
        plan_from(model, budget, cancel, on_improve, Instant::now()).map(|(o, _)| o)
    }
}

/// Plans `model` with the clock started at `started`.
fn plan_from(
    model: &Model,
    budget: &Budget,
    cancel: &CancelToken,
    mut on_improve: impl FnMut(&Plan),
    started: Instant,
) -> Result<(PlanOutcome, Vec<Improvement>), PlanError> {
    let widths = widths(budget.branching, model.tasks.len())?;
    let (roots, warnings) = emergency::roots(model);
    let threads = worker_threads(budget.threads);
    let shared = Shared {
        model,
        roots: &roots,
        deadline: deadline(started, budget.time_limit),
        cancel,
        max_expansions: budget.max_expansions,
        stop: AtomicBool::new(false),
        expansions: AtomicU64::new(0),
        partial_plans: AtomicU64::new(0),
        best: Mutex::new(None),
        improved: Condvar::new(),
        widest_done: AtomicUsize::new(0),
        width_now: AtomicUsize::new(widths[0]),
        exhausted: AtomicBool::new(false),
        running: AtomicUsize::new(threads),
        started,
        history: Mutex::new(Vec::new()),
    };
    let max_width = widths.last().copied().unwrap_or(1);
    let stats = |shared: &Shared<'_>| SearchStats {
        elapsed_ms: started.elapsed().as_secs_f64() * 1e3,
        expansions: shared.expansions.load(Ordering::Relaxed),
        partial_plans: shared.partial_plans.load(Ordering::Relaxed),
        exhausted: shared.exhausted.load(Ordering::Relaxed),
        width: shared
            .widest_done
            .load(Ordering::Relaxed)
            .max(shared.width_now.load(Ordering::Relaxed)),
    };
    if budget.time_limit <= INLINE_LIMIT {
        // One worker on the calling thread: no thread to start, and none to wake
        // this one at the end.
        shared.running.store(1, Ordering::Relaxed);
        Worker::new(&shared, budget.seed, true, max_width).run_walk(&widths);
    } else {
        run_threads(
            &shared,
            &widths,
            budget.seed,
            threads,
            max_width,
            &roots,
            &stats,
            &mut on_improve,
        );
    }
    let final_stats = stats(&shared);
    let history = shared.history.into_inner().unwrap_or_default();
    let best = shared.best.into_inner().ok().flatten().unwrap_or_default();
    let plan = build_plan(
        model,
        &roots[best.root.min(roots.len() - 1)],
        &best.steps,
        final_stats,
    );
    if budget.time_limit <= INLINE_LIMIT && !history.is_empty() {
        on_improve(&plan);
    }
    Ok((PlanOutcome { plan, warnings }, history))
}

/// Runs `threads` workers on threads of their own and waits for them, handing every
/// new best plan to `on_improve`.
#[allow(clippy::too_many_arguments)]
fn run_threads(
    shared: &Shared<'_>,
    widths: &[usize],
    seed: u64,
    threads: usize,
    max_width: usize,
    roots: &[Root],
    stats: &dyn Fn(&Shared<'_>) -> SearchStats,
    on_improve: &mut impl FnMut(&Plan),
) {
    std::thread::scope(|scope| {
        scope.spawn(move || Worker::new(shared, seed, threads == 1, max_width).run_walk(widths));
        // The second worker improves complete plans; any others dive.
        if threads > 1 {
            let seed = seed.wrapping_add(1);
            scope.spawn(move || improve::run(shared, seed));
        }
        for i in 2..threads {
            let seed = seed.wrapping_add(i as u64);
            scope.spawn(move || Worker::new(shared, seed, false, max_width).run_dives());
        }
        report_improvements(shared, roots, stats, on_improve);
    });
}

/// Waits for the workers, handing every new best plan to `on_improve`.
fn report_improvements(
    shared: &Shared<'_>,
    roots: &[Root],
    stats: &dyn Fn(&Shared<'_>) -> SearchStats,
    on_improve: &mut impl FnMut(&Plan),
) {
    let mut seen = 0u64;
    loop {
        let Ok(guard) = shared.best.lock() else {
            return;
        };
        let (guard, _) =
            match shared
                .improved
                .wait_timeout_while(guard, Duration::from_millis(50), |b| {
                    b.as_ref().is_none_or(|b| b.version == seen)
                        && shared.running.load(Ordering::Acquire) > 0
                }) {
                Ok(r) => r,
                Err(_) => return,
            };
        let fresh: Option<Incumbent> = guard.as_ref().filter(|b| b.version != seen).cloned();
        drop(guard);
        // Past the deadline the final plan is being built anyway: a large one takes a
        // while, so none is built here as well.
        if let Some(best) = fresh.filter(|_| Instant::now() < shared.deadline) {
            seen = best.version;
            on_improve(&build_plan(
                shared.model,
                &roots[best.root],
                &best.steps,
                stats(shared),
            ));
        }
        if shared.running.load(Ordering::Acquire) == 0 {
            return;
        }
    }
}

/// Most worker threads per available CPU: more only add switching, and an absurd count
/// would exhaust the process's threads before the search started.
pub const THREADS_PER_CPU: usize = 4;

/// The number of workers for a requested count: at least one, at most
/// [`THREADS_PER_CPU`] per CPU.
fn worker_threads(requested: usize) -> usize {
    let cpus = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    requested.clamp(1, cpus.saturating_mul(THREADS_PER_CPU).max(1))
}

/// Budgets up to this run one worker on the calling thread, whatever
/// [`Budget::threads`] asks: under load, starting a thread and waking the caller at the
/// end can each take longer than a short budget (an emergency re-plan has 5 ms).
pub const INLINE_LIMIT: Duration = Duration::from_millis(10);

/// When a search started at `started` must stop; a limit past the clock's range
/// (`Duration::MAX`, say) saturates to a century, which no planning call outlives.
fn deadline(started: Instant, limit: Duration) -> Instant {
    const CENTURY: Duration = Duration::from_secs(100 * 365 * 24 * 3600);
    started
        .checked_add(limit)
        .or_else(|| started.checked_add(CENTURY))
        .unwrap_or(started)
}

/// The branching factors the walk goes through.
fn widths(branching: Branching, tasks: usize) -> Result<Vec<usize>, PlanError> {
    // A width at or above the number of tasks keeps every child: nothing wider exists.
    let full = tasks.max(1);
    match branching {
        Branching::Fixed(0) => Err(PlanError::Budget(BudgetError::ZeroBranching)),
        Branching::Fixed(b) => Ok(vec![b.min(full)]),
        Branching::Widening { max: 0 } => Err(PlanError::Budget(BudgetError::ZeroWidest)),
        Branching::Widening { max } => {
            let top = max.min(full);
            let mut out = vec![1];
            let mut w = 1;
            while w < top {
                // 1, 2, 3, 4, 6, 8, 12, 16, ...: each step about 1.4x wider.
                w = if w < 4 { w + 1 } else { w + w / 2 }.min(top);
                out.push(w);
            }
            Ok(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_absurd_thread_count_is_clamped_to_a_few_per_cpu() {
        let cpus = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
        assert_eq!(worker_threads(0), 1);
        assert_eq!(worker_threads(1), 1);
        assert_eq!(worker_threads(usize::MAX), cpus * THREADS_PER_CPU);
    }

    #[test]
    fn a_time_limit_past_the_clock_saturates_instead_of_overflowing() {
        let now = Instant::now();
        assert!(deadline(now, Duration::MAX) > now + Duration::from_secs(365 * 24 * 3600));
        assert_eq!(
            deadline(now, Duration::from_millis(5)),
            now + Duration::from_millis(5)
        );
    }

    #[test]
    fn widening_goes_up_to_the_number_of_tasks_and_no_further() {
        let w = widths(Branching::Widening { max: usize::MAX }, 10).unwrap();
        assert_eq!(w, vec![1, 2, 3, 4, 6, 9, 10]);
        assert_eq!(widths(Branching::Fixed(8), 3).unwrap(), vec![3]);
        assert!(matches!(
            widths(Branching::Fixed(0), 3),
            Err(PlanError::Budget(BudgetError::ZeroBranching))
        ));
        assert!(matches!(
            widths(Branching::Widening { max: 0 }, 3),
            Err(PlanError::Budget(BudgetError::ZeroWidest))
        ));
    }
}

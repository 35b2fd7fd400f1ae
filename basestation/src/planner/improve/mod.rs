//! The improvement phase: a large-neighbourhood search over complete plans that runs
//! beside the tree search and shares its best plan.
//!
//! The tree search (thesis 3.3.2) finds a first plan at once and proves optimality
//! when the tree is small, but its depth-first walk changes early steps only slowly, so
//! on a large case the makespan of a plan at 100 ms could be far from that at 10 s.
//! The large-neighbourhood search ([`lns`]) repairs exactly that: it takes a few related
//! tasks out of the best plan and re-inserts them with the coalition-aware insertion
//! ([`insert`]). Both sides read and write the same incumbent, so the walk prunes with
//! the improved bound and the improver restarts from any better plan the walk finds.
//!
//! With one worker thread the improver runs in bursts between slices of the walk,
//! counted in expansions, so a run with `--threads 1` depends only on its seed and on
//! where the clock stops it; with two or more, it has a thread of its own.

mod destroy;
mod history;
mod insert;
mod lns;
mod share;
mod shorten;
mod solution;

use std::sync::atomic::Ordering;
use std::time::Instant;

pub use history::Improvement;

use crate::planner::anytime_search::Shared;
use lns::{Halt, Lns};
use solution::Found;

/// Improvement steps per burst in a thread of its own, between reads of the shared
/// best plan.
const THREAD_BURST: u64 = 8;

/// An improver tied to the shared state of one planning call.
pub(crate) struct Improver<'a> {
    /// Made at the first burst: compiling its tables takes a while on a large model.
    lns: Option<Lns<'a>>,
    shared_model: &'a crate::planner::model::Model,
    roots: &'a [crate::planner::search_state::Root],
    seed: u64,
    halt: Halt<'a>,
    /// Version of the shared best plan last looked at.
    seen: u64,
    /// Whether the improver has built its own first plan.
    constructed: bool,
}

impl<'a> Improver<'a> {
    /// An improver over the model and roots of `shared`.
    pub fn new(shared: &'a Shared<'_>, seed: u64) -> Self {
        let halt = Halt {
            deadline: shared.deadline,
            stop: &shared.stop,
            cancel: shared.cancel,
        };
        Improver {
            lns: None,
            shared_model: shared.model,
            roots: shared.roots,
            seed,
            halt,
            seen: 0,
            constructed: false,
        }
    }

    /// Runs improvement steps (building a first plan if it has none) until `steps`
    /// are done or `work` tasks have been timed; true when the search must stop.
    pub fn burst(&mut self, shared: &Shared<'_>, steps: u64, work: u64) -> bool {
        if must_stop(shared) {
            return true;
        }
        let (model, roots, seed, halt) = (self.shared_model, self.roots, self.seed, self.halt);
        let lns = self
            .lns
            .get_or_insert_with(|| Lns::new(model, roots, seed, halt));
        let until = lns.work().saturating_add(work);
        if !self.constructed {
            // Its own first plan, by insertion: on a large team far sooner complete
            // than the walk's first dive, and often better.
            self.constructed = true;
            if let Some(found) = lns.construct() {
                offer(shared, &found);
            }
        }
        sync(shared, lns, &mut self.seen);
        if !lns.started() {
            return must_stop(shared);
        }
        for _ in 0..steps {
            if lns.work() >= until {
                break;
            }
            if must_stop(shared) {
                return true;
            }
            if let Some(found) = lns.step() {
                offer(shared, &found);
            }
        }
        false
    }
}

/// Adopts the shared best plan into `lns` when it is new (`seen`: the version last
/// looked at) and better than its own.
fn sync(shared: &Shared<'_>, lns: &mut Lns<'_>, seen: &mut u64) {
    let Ok(guard) = shared.best.lock() else {
        return;
    };
    let Some(best) = guard.as_ref().filter(|b| b.version != *seen) else {
        return;
    };
    *seen = best.version;
    let found = Found {
        root: best.root,
        steps: best.steps.clone(),
        value: best.value,
        makespan: best.makespan,
    };
    drop(guard);
    lns.adopt(&found);
}

/// Runs the improver on a thread of its own until the search stops.
pub(crate) fn run(shared: &Shared<'_>, seed: u64) {
    let _sign_off = SignOff(shared);
    let mut improver = Improver::new(shared, seed);
    while !improver.burst(shared, THREAD_BURST, u64::MAX) {}
}

/// Whether time is up, the call was cancelled or the search stopped; sets the stop
/// flag for the others in the first two cases.
fn must_stop(shared: &Shared<'_>) -> bool {
    if shared.cancel.is_cancelled() || Instant::now() >= shared.deadline {
        shared.stop.store(true, Ordering::Relaxed);
    }
    shared.stop.load(Ordering::Relaxed)
}

fn offer(shared: &Shared<'_>, found: &Found) {
    shared.offer(found.value, found.makespan, found.root, || {
        found.steps.clone()
    });
}

/// Signs the improver's thread off, even when it unwinds, so the caller waiting for
/// the workers never waits for one that is gone.
struct SignOff<'s, 'a>(&'s Shared<'a>);

impl Drop for SignOff<'_, '_> {
    fn drop(&mut self) {
        self.0.running.fetch_sub(1, Ordering::AcqRel);
        self.0.improved.notify_all();
    }
}

#[cfg(test)]
mod tests;

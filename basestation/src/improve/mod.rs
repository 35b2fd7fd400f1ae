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
mod solution;

use std::sync::atomic::Ordering;
use std::time::Instant;

pub use history::Improvement;

use crate::anytime_search::Shared;
use lns::Lns;
use solution::Found;

/// Improvement steps per burst in a thread of its own, between reads of the shared
/// best plan.
const THREAD_BURST: u64 = 8;

/// An improver tied to the shared state of one planning call.
pub(crate) struct Improver<'a> {
    lns: Lns<'a>,
    /// Version of the shared best plan last looked at.
    seen: u64,
}

impl<'a> Improver<'a> {
    /// An improver over the model and roots of `shared`.
    pub fn new(shared: &Shared<'a>, seed: u64) -> Self {
        Improver {
            lns: Lns::new(shared.model, shared.roots, seed),
            seen: 0,
        }
    }

    /// Runs improvement steps (building a first plan if it has none) until `steps`
    /// are done or `work` tasks have been timed; true when the search must stop.
    pub fn burst(&mut self, shared: &Shared<'_>, steps: u64, work: u64) -> bool {
        let until = self.lns.work().saturating_add(work);
        if must_stop(shared) {
            return true;
        }
        self.sync(shared);
        if !self.lns.started() {
            if let Some(found) = self.lns.construct() {
                offer(shared, &found);
            }
            self.sync(shared);
        }
        for _ in 0..steps {
            if self.lns.work() >= until {
                break;
            }
            if must_stop(shared) {
                return true;
            }
            if let Some(found) = self.lns.step() {
                offer(shared, &found);
            }
        }
        false
    }

    /// Adopts the shared best plan when it is new and better than the improver's own.
    fn sync(&mut self, shared: &Shared<'_>) {
        let Ok(guard) = shared.best.lock() else {
            return;
        };
        let Some(best) = guard.as_ref().filter(|b| b.version != self.seen) else {
            return;
        };
        self.seen = best.version;
        let found = Found {
            root: best.root,
            steps: best.steps.clone(),
            value: best.value,
            makespan: best.makespan,
        };
        drop(guard);
        self.lns.adopt(&found);
    }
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

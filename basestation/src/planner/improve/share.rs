//! How the tree search and the improvement phase share the best plan: one incumbent,
//! replaced under its lock only by a better plan, with every replacement recorded for
//! the quality-against-time log.

use crate::planner::anytime_search::{Incumbent, Shared};
use crate::planner::improve::Improvement;
use crate::planner::improve::lns::better;
use crate::planner::model::AgentSet;

impl Shared<'_> {
    /// Makes the plan of `steps` from `root` the best one if it beats it; true if so.
    pub fn offer(
        &self,
        value: f64,
        makespan: f64,
        root: usize,
        steps: impl FnOnce() -> Vec<(usize, AgentSet)>,
    ) -> bool {
        let Ok(mut guard) = self.best.lock() else {
            return false;
        };
        if !better(
            value,
            makespan,
            guard.as_ref().map(|b| (b.value, b.makespan)),
        ) {
            return false;
        }
        let version = guard.as_ref().map_or(1, |b| b.version + 1);
        let steps = steps();
        if let Ok(mut history) = self.history.lock() {
            history.push(Improvement {
                elapsed_ms: (self.started.elapsed().as_secs_f64() * 1e6).round() / 1e3,
                tasks_done: steps.len(),
                value,
                makespan_s: (makespan * 1e6).round() / 1e6,
            });
        }
        *guard = Some(Incumbent {
            value,
            makespan,
            root,
            steps,
            version,
        });
        drop(guard);
        self.improved.notify_all();
        true
    }
}

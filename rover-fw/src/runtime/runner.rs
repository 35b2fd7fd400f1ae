//! Runs the navigation loops at their rates: each loop measures its real period,
//! counts overruns and hardware errors, and hands the failsafe a loop that keeps
//! failing.
//!
//! Two runners share the same loop bodies and timing: [`NavLoops::run_lockstep`]
//! interleaves them on one thread in time order (deterministic with a
//! [`ManualClock`](super::clock::ManualClock), for closed-loop tests and replays),
//! [`NavLoops::run_threaded`] gives each its own thread (the rover: a control loop
//! blocked on the servo line must not stall localisation).

use std::sync::Arc;
use std::time::{Duration, Instant};

use super::clock::Clock;
use super::shared::{FailsafeReason, LoopStats, Shared};
use super::tasks::NavLoop;

/// Schedules and measures one loop.
#[derive(Debug, Clone)]
pub struct LoopTimer {
    period: Duration,
    next_due: Duration,
    last_start: Option<Duration>,
    consecutive_errors: u32,
    failsafe_after_errors: u32,
    /// A loop overrunning every cycle for this long triggers the failsafe.
    overrun_limit: Option<Duration>,
    /// Start of the cycle that began the current run of overruns.
    overrunning_since: Option<Duration>,
    stats: LoopStats,
}

impl LoopTimer {
    /// A timer for loop `name` at `hz`, due at once; `failsafe_after_errors`
    /// consecutive failed cycles trigger the failsafe.
    pub fn new(name: &'static str, hz: f64, failsafe_after_errors: u32) -> Self {
        Self {
            // Rates are validated at config load; the clamp keeps a bad caller
            // from turning a zero rate into a panic.
            period: Duration::from_secs_f64(1.0 / hz.clamp(1e-3, 1e4)),
            next_due: Duration::ZERO,
            last_start: None,
            consecutive_errors: 0,
            failsafe_after_errors,
            overrun_limit: None,
            overrunning_since: None,
            stats: LoopStats {
                name,
                target_hz: hz,
                ..LoopStats::default()
            },
        }
    }

    /// When the next cycle should start.
    pub fn due(&self) -> Duration {
        self.next_due
    }

    /// The statistics so far.
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// Runs one cycle of `task` now, measuring it.
    pub fn run_cycle(&mut self, task: &mut dyn NavLoop, clock: &dyn Clock, shared: &Shared) {
        let start = clock.now();
        let period_s = self.period.as_secs_f64();
        let dt_s = self
            .last_start
            .map_or(period_s, |last| (start - last).as_secs_f64());
        self.last_start = Some(start);
        let wall = Instant::now();
        let result = task.cycle(dt_s, shared);
        let work_s = wall.elapsed().as_secs_f64();
        // Overrun: the work outlasted the period (on the loop's clock or the wall
        // clock), or this cycle started more than half a period late.
        let clock_work_s = (clock.now() - start).as_secs_f64();
        let overrun = dt_s > 1.5 * period_s || clock_work_s > period_s || work_s > period_s;
        self.record(dt_s, work_s, overrun);
        self.watch_overrun(overrun, start, clock.now(), shared);
        match result {
            Ok(()) => self.consecutive_errors = 0,
            Err(err) => {
                self.stats.hardware_errors += 1;
                self.consecutive_errors += 1;
                tracing::warn!(name = self.stats.name, %err, "navigation loop: hardware error");
                if self.consecutive_errors >= self.failsafe_after_errors {
                    shared.failsafe().trigger(FailsafeReason::HardwareErrors {
                        loop_name: self.stats.name,
                        count: self.consecutive_errors,
                        last: err.to_string(),
                    });
                }
            }
        }
        // Late cycles are not made up for with a burst: the next one runs with the
        // real, longer dt, so every algorithm still integrates the whole interval.
        self.next_due += self.period;
        if self.next_due < start {
            // This cycle started late (a stall before it): keep the period from here.
            self.next_due = start + self.period;
        }
        let now = clock.now();
        if self.next_due < now {
            self.next_due = now;
        }
        shared.record_stats(&self.stats);
    }

    /// Sets how long the loop may overrun every cycle before the failsafe stops
    /// the rover (`None`: never).
    pub fn set_overrun_limit(&mut self, limit: Option<Duration>) {
        self.overrun_limit = limit;
    }

    /// Triggers the failsafe once the loop has overrun in every cycle for longer
    /// than its limit: its outputs are then too stale to steer by.
    fn watch_overrun(&mut self, overrun: bool, start: Duration, now: Duration, shared: &Shared) {
        if !overrun || self.stats.cycles < 2 {
            self.overrunning_since = None;
            return;
        }
        let since = *self.overrunning_since.get_or_insert(start);
        if let Some(limit) = self.overrun_limit
            && now.saturating_sub(since) > limit
        {
            shared.failsafe().trigger(FailsafeReason::Overrun {
                loop_name: self.stats.name,
                overrunning_s: (now - since).as_secs_f64(),
                limit_s: limit.as_secs_f64(),
            });
        }
    }

    fn record(&mut self, dt_s: f64, work_s: f64, overrun: bool) {
        let s = &mut self.stats;
        s.cycles += 1;
        if s.cycles > 1 {
            let measured = (s.cycles - 1) as f64;
            s.mean_period_s += (dt_s - s.mean_period_s) / measured;
            s.max_period_s = s.max_period_s.max(dt_s);
            s.last_period_s = dt_s;
            if overrun {
                s.overruns += 1;
                tracing::warn!(
                    name = s.name,
                    period_s = dt_s,
                    work_s,
                    "navigation loop overran its period"
                );
            }
        }
        s.max_work_s = s.max_work_s.max(work_s);
        s.total_work_s += work_s;
    }
}

/// The navigation loops with their timers.
pub struct NavLoops {
    loops: Vec<(Box<dyn NavLoop>, LoopTimer)>,
}

impl NavLoops {
    /// No loops yet.
    pub fn new() -> Self {
        Self { loops: Vec::new() }
    }

    /// Adds `task` at `hz`.
    pub fn add(&mut self, task: Box<dyn NavLoop>, hz: f64, failsafe_after_errors: u32) {
        let timer = LoopTimer::new(task.name(), hz, failsafe_after_errors);
        self.loops.push((task, timer));
    }

    /// Lets every loop overrun in every cycle for at most `limit` before the
    /// failsafe stops the rover.
    pub fn set_overrun_limit(&mut self, limit: Duration) {
        for (_, timer) in &mut self.loops {
            timer.set_overrun_limit(Some(limit));
        }
    }

    /// Runs every loop on this thread, always the one due first (ties in the
    /// order added), until `stop` says so or [`Shared::shut_down`] is called.
    pub fn run_lockstep(
        &mut self,
        clock: &dyn Clock,
        shared: &Shared,
        mut stop: impl FnMut(&Shared, Duration) -> bool,
    ) -> Vec<LoopStats> {
        while shared.running() {
            let Some((task, timer)) = self.loops.iter_mut().min_by_key(|(_, timer)| timer.due())
            else {
                break;
            };
            clock.sleep_until(timer.due());
            if stop(shared, clock.now()) {
                break;
            }
            timer.run_cycle(task.as_mut(), clock, shared);
        }
        self.loops
            .iter()
            .map(|(_, timer)| timer.stats().clone())
            .collect()
    }

    /// Runs each loop on its own thread until `stop` (polled every `poll`) says so;
    /// returns the loops' statistics. A loop thread that panics triggers the failsafe.
    pub fn run_threaded(
        self,
        clock: Arc<dyn Clock>,
        shared: Arc<Shared>,
        poll: Duration,
        mut stop: impl FnMut(&Shared) -> bool,
    ) -> Vec<LoopStats> {
        let handles: Vec<_> = self
            .loops
            .into_iter()
            .map(|(mut task, mut timer)| {
                let (clock, shared) = (Arc::clone(&clock), Arc::clone(&shared));
                std::thread::spawn(move || {
                    let _guard = PanicStop {
                        shared: &shared,
                        name: timer.stats().name,
                    };
                    while shared.running() {
                        clock.sleep_until(timer.due());
                        if !shared.running() {
                            break;
                        }
                        timer.run_cycle(task.as_mut(), clock.as_ref(), &shared);
                    }
                    timer.stats().clone()
                })
            })
            .collect();
        while shared.running() && !stop(&shared) && handles.iter().all(|h| !h.is_finished()) {
            std::thread::sleep(poll);
        }
        shared.shut_down();
        handles.into_iter().filter_map(|h| h.join().ok()).collect()
    }
}

impl Default for NavLoops {
    fn default() -> Self {
        Self::new()
    }
}

/// Stops the wheels when a loop thread unwinds.
struct PanicStop<'a> {
    shared: &'a Shared,
    name: &'static str,
}

impl Drop for PanicStop<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.shared
                .failsafe()
                .trigger(FailsafeReason::Panicked(self.name));
            self.shared.shut_down();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::runtime::clock::ManualClock;
    use crate::runtime::hardware::{DriveActuator, DriveCommand, HardwareError};
    use crate::runtime::shared::Failsafe;

    struct NoServos;

    impl DriveActuator for NoServos {
        fn apply(&mut self, _command: &DriveCommand) -> Result<(), HardwareError> {
            Ok(())
        }

        fn stop_all(&mut self) -> Result<(), HardwareError> {
            Ok(())
        }
    }

    /// A loop whose work takes `work` on the manual clock, every cycle from the
    /// second second on.
    struct Stalling {
        clock: Arc<ManualClock>,
        work: Duration,
    }

    impl NavLoop for Stalling {
        fn name(&self) -> &'static str {
            "control"
        }

        fn cycle(&mut self, _dt_s: f64, _shared: &Shared) -> Result<(), HardwareError> {
            if self.clock.now() >= Duration::from_secs(1) {
                self.clock.advance(self.work);
            }
            Ok(())
        }
    }

    fn run(work: Duration) -> Option<FailsafeReason> {
        let clock = Arc::new(ManualClock::new());
        let shared = Shared::new(Failsafe::new(Arc::new(Mutex::new(NoServos))));
        let mut loops = NavLoops::new();
        let task = Stalling {
            clock: Arc::clone(&clock),
            work,
        };
        loops.add(Box::new(task), 10.0, 5);
        loops.set_overrun_limit(Duration::from_secs(2));
        loops.run_lockstep(clock.as_ref(), &shared, |shared, now| {
            now > Duration::from_secs(6) || shared.failsafe().is_triggered()
        });
        shared.failsafe().reason()
    }

    #[test]
    fn a_loop_overrunning_longer_than_its_limit_triggers_the_failsafe() {
        let reason = run(Duration::from_millis(150)).expect("failsafe");
        assert!(
            matches!(reason, FailsafeReason::Overrun { loop_name: "control", overrunning_s, .. } if overrunning_s > 2.0),
            "{reason:?}"
        );
        // Work inside the period is no overrun.
        assert_eq!(run(Duration::from_millis(60)), None);
    }
}

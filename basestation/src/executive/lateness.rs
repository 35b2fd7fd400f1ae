//! Is an agent running late? Judged on its progress along the traverse averaged over a
//! time window, not on its instantaneous speed: the thesis (4.2.4) reports that
//! instantaneous speed flagged agents as late on every small perturbation.

use std::collections::VecDeque;

/// Remaining distance to the goal over a sliding window of mission time.
#[derive(Debug, Clone)]
pub struct ProgressWindow {
    window_s: f64,
    samples: VecDeque<(f64, f64)>,
}

impl ProgressWindow {
    /// A window `window_s` mission seconds long.
    pub fn new(window_s: f64) -> Self {
        Self {
            window_s,
            samples: VecDeque::new(),
        }
    }

    /// Forgets everything (a new traverse starts).
    pub fn reset(&mut self) {
        self.samples.clear();
    }

    /// Records the remaining distance `remaining_m` at mission time `t_s`.
    pub fn record(&mut self, t_s: f64, remaining_m: f64) {
        if self.samples.back().is_some_and(|(t, _)| *t >= t_s) {
            return;
        }
        self.samples.push_back((t_s, remaining_m));
        while self.samples.len() > 2
            && self
                .samples
                .front()
                .is_some_and(|(t, _)| t_s - *t > self.window_s)
        {
            self.samples.pop_front();
        }
    }

    /// Average closing speed over the window, m/s; `None` until the window is at least
    /// half full.
    pub fn closing_speed(&self) -> Option<f64> {
        let (t0, d0) = *self.samples.front()?;
        let (t1, d1) = *self.samples.back()?;
        if t1 - t0 < self.window_s / 2.0 {
            return None;
        }
        Some((d0 - d1) / (t1 - t0))
    }

    /// Predicted arrival, mission s, from the averaged progress of an agent planned to
    /// move at `nominal_mps`; `None` until known. Always finite: an agent closing at
    /// less than [`STALL_FRACTION`] of its planned speed is stalled, and is predicted
    /// to arrive as if it set off again now at that speed, so its delay grows with
    /// every second it stands instead of being infinite.
    pub fn predicted_arrival_s(&self, nominal_mps: f64) -> Option<f64> {
        let v = self.closing_speed()?;
        let (t1, d1) = *self.samples.back()?;
        let nominal = nominal_mps.max(MIN_SPEED_MPS);
        let speed = if v < nominal * STALL_FRACTION {
            nominal
        } else {
            v
        };
        Some(t1 + d1 / speed)
    }

    /// Whether the agent, planned at `nominal_mps`, has closed on its goal at less
    /// than [`STALL_FRACTION`] of that speed over the window (false until known).
    pub fn is_stalled(&self, nominal_mps: f64) -> bool {
        let nominal = nominal_mps.max(MIN_SPEED_MPS);
        self.closing_speed()
            .is_some_and(|v| v < nominal * STALL_FRACTION)
    }
}

/// Below this share of its planned speed, averaged over the window, an agent counts
/// as stalled rather than slow.
pub const STALL_FRACTION: f64 = 0.05;

/// The slowest planned speed the prediction divides by, m/s (the scenario's lower
/// bound on `speed`).
const MIN_SPEED_MPS: f64 = 1e-3;

/// What to do about a predicted delay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lateness {
    /// On time (under a second late).
    OnTime,
    /// Late by this much: dependent actions wait, nothing is re-planned.
    Shift(f64),
    /// So late that the team is re-planned.
    Replan(f64),
    /// Standing still and so late that the team is re-planned without the agent until
    /// it moves again (planning it in would only give it the same traverse).
    Stalled(f64),
}

/// Classifies the predicted delay of a traverse that should end at `planned_end_s`,
/// by an agent planned to move at `nominal_mps`.
pub fn judge(
    window: &ProgressWindow,
    planned_end_s: f64,
    replan_above_s: f64,
    nominal_mps: f64,
) -> Lateness {
    let Some(arrival) = window.predicted_arrival_s(nominal_mps) else {
        return Lateness::OnTime;
    };
    let delay = arrival - planned_end_s;
    if delay > replan_above_s {
        if window.is_stalled(nominal_mps) {
            Lateness::Stalled(delay)
        } else {
            Lateness::Replan(delay)
        }
    } else if delay > 1.0 {
        Lateness::Shift(delay)
    } else {
        Lateness::OnTime
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_stop_does_not_make_an_agent_late_but_a_slow_traverse_does() {
        // 1 m/s planned over 20 m, arriving at t = 20 s.
        let mut w = ProgressWindow::new(4.0);
        for i in 0..=40 {
            let t = f64::from(i) * 0.1;
            // Stands still for half a second at t = 3 s (instantaneous speed 0), then
            // makes up for it at twice the speed.
            let covered = if t < 3.0 {
                t
            } else if t < 3.5 {
                3.0
            } else {
                (3.0 + (t - 3.5) * 2.0).min(t)
            };
            w.record(t, 20.0 - covered);
        }
        assert_eq!(judge(&w, 20.0, 10.0, 1.0), Lateness::OnTime);

        let mut slow = ProgressWindow::new(4.0);
        for i in 0..=40 {
            let t = f64::from(i) * 0.1;
            slow.record(t, 20.0 - 0.5 * t);
        }
        match judge(&slow, 20.0, 10.0, 1.0) {
            Lateness::Replan(d) => assert!((d - 20.0).abs() < 0.5, "delay {d}"),
            other => panic!("expected a re-plan, got {other:?}"),
        }
        assert!(matches!(judge(&slow, 20.0, 30.0, 1.0), Lateness::Shift(_)));
    }

    #[test]
    fn nothing_is_judged_before_half_a_window_of_samples() {
        let mut w = ProgressWindow::new(4.0);
        w.record(0.0, 10.0);
        w.record(1.0, 10.0);
        assert_eq!(w.predicted_arrival_s(1.0), None);
        w.record(2.5, 10.0);
        assert!(w.predicted_arrival_s(1.0).is_some());
    }

    #[test]
    fn an_agent_standing_still_is_stalled_with_a_finite_delay_that_grows() {
        // 2 m/s planned, 10 m to go, arriving at t = 5 s; it never moves.
        let mut w = ProgressWindow::new(4.0);
        let mut last = f64::NEG_INFINITY;
        for i in 0..=100 {
            let t = f64::from(i) * 0.1;
            w.record(t, 10.0);
            let Some(arrival) = w.predicted_arrival_s(2.0) else {
                continue;
            };
            // As if it set off now at its planned speed.
            assert!((arrival - (t + 5.0)).abs() < 1e-9, "{arrival} at {t}");
            assert!(arrival > last);
            last = arrival;
            assert!(w.is_stalled(2.0));
        }
        assert_eq!(judge(&w, 5.0, 30.0, 2.0), Lateness::Shift(last - 5.0));
        assert!(matches!(judge(&w, 5.0, 3.0, 2.0), Lateness::Stalled(d) if d.is_finite()));
        // Creeping at a tenth of its speed is slow, not stalled.
        let mut slow = ProgressWindow::new(4.0);
        for i in 0..=40 {
            let t = f64::from(i) * 0.1;
            slow.record(t, 10.0 - 0.2 * t);
        }
        assert!(!slow.is_stalled(2.0));
        assert!(matches!(judge(&slow, 5.0, 3.0, 2.0), Lateness::Replan(_)));
    }
}

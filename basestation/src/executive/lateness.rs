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

    /// Predicted arrival, mission s, from the averaged progress; `None` until known,
    /// infinity when the agent makes no progress.
    pub fn predicted_arrival_s(&self) -> Option<f64> {
        let v = self.closing_speed()?;
        let (t1, d1) = *self.samples.back()?;
        if v <= 1e-6 {
            return Some(f64::INFINITY);
        }
        Some(t1 + d1 / v)
    }
}

/// What to do about a predicted delay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lateness {
    /// On time (under a second late).
    OnTime,
    /// Late by this much: dependent actions wait, nothing is re-planned.
    Shift(f64),
    /// So late that the team is re-planned.
    Replan(f64),
}

/// Classifies the predicted delay of a step that should end at `planned_end_s`.
pub fn judge(window: &ProgressWindow, planned_end_s: f64, replan_above_s: f64) -> Lateness {
    let Some(arrival) = window.predicted_arrival_s() else {
        return Lateness::OnTime;
    };
    let delay = arrival - planned_end_s;
    if delay > replan_above_s {
        Lateness::Replan(delay)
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
        assert_eq!(judge(&w, 20.0, 10.0), Lateness::OnTime);

        let mut slow = ProgressWindow::new(4.0);
        for i in 0..=40 {
            let t = f64::from(i) * 0.1;
            slow.record(t, 20.0 - 0.5 * t);
        }
        match judge(&slow, 20.0, 10.0) {
            Lateness::Replan(d) => assert!((d - 20.0).abs() < 0.5, "delay {d}"),
            other => panic!("expected a re-plan, got {other:?}"),
        }
        assert!(matches!(judge(&slow, 20.0, 30.0), Lateness::Shift(_)));
    }

    #[test]
    fn nothing_is_judged_before_half_a_window_of_samples() {
        let mut w = ProgressWindow::new(4.0);
        w.record(0.0, 10.0);
        w.record(1.0, 10.0);
        assert_eq!(w.predicted_arrival_s(), None);
        w.record(2.5, 10.0);
        assert_eq!(w.predicted_arrival_s(), Some(f64::INFINITY));
    }
}

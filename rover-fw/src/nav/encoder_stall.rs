//! Encoders that stopped counting altogether (a dead counter board, lost encoder
//! power), a guard the thesis's dead reckoning (section 6.4.2, eq. 6.25) does not
//! have: every wheel then reads zero travel, which dead reckoning cannot tell
//! from a rover standing still, so the believed pose freezes while the rover
//! drives on. What gives it away is time: wheels driven for a while must move.

use std::collections::VecDeque;

use crate::config::nav::OdometryConfig;

/// A stall found by [`EncoderStall::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    /// How long the wheels had been driven, seconds.
    pub driven_s: f64,
    /// Travel dead reckoning measured over that time, metres.
    pub travel_m: f64,
}

/// What the failsafe reports when it stops the rover for a stall.
impl std::fmt::Display for Stall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "wheel encoders measured {:.3} m of travel in {:.1} s of driving - \
             check the counter board, its power and the encoder wiring",
            self.travel_m, self.driven_s
        )
    }
}

/// Watches the measured travel while a non-zero drive command is out.
#[derive(Debug, Clone)]
pub struct EncoderStall {
    after_s: f64,
    min_travel_m: f64,
    /// (dt, travel) of the recent driven steps, newest last, covering `after_s`.
    window: VecDeque<(f64, f64)>,
}

impl EncoderStall {
    /// A detector with the `[nav.odometry]` stall settings.
    pub fn new(config: &OdometryConfig) -> Self {
        Self {
            after_s: config.stall_after_s,
            min_travel_m: config.stall_travel_m,
            window: VecDeque::new(),
        }
    }

    /// One localisation step of `dt_s` in which dead reckoning measured
    /// `travel_m`; `driving` is true while a non-zero command is out. Returns the
    /// stall once the wheels have been driven for the configured time with less
    /// than the configured travel.
    pub fn step(&mut self, dt_s: f64, driving: bool, travel_m: f64) -> Option<Stall> {
        if !driving {
            // A stop (or a start) begins a new window: the servos' latency and
            // spin-up after a start must not count against the encoders.
            self.window.clear();
            return None;
        }
        self.window.push_back((dt_s.max(0.0), travel_m.abs()));
        while self.window.len() > 1 && self.span_s() - self.window[0].0 >= self.after_s {
            self.window.pop_front();
        }
        let driven_s = self.span_s();
        let travel_m: f64 = self.window.iter().map(|&(_, d)| d).sum();
        (driven_s >= self.after_s && travel_m < self.min_travel_m)
            .then_some(Stall { driven_s, travel_m })
    }

    fn span_s(&self) -> f64 {
        self.window.iter().map(|&(dt, _)| dt).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detector() -> EncoderStall {
        EncoderStall::new(&OdometryConfig::default())
    }

    /// Steps at 20 Hz for `seconds`, returning the first stall.
    fn run(stall: &mut EncoderStall, seconds: f64, driving: bool, travel_m: f64) -> Option<Stall> {
        let steps = (seconds * 20.0).round() as usize;
        (0..steps).find_map(|_| stall.step(0.05, driving, travel_m))
    }

    #[test]
    fn driven_wheels_with_no_travel_are_a_stall_after_the_configured_time() {
        let mut stall = detector();
        assert_eq!(run(&mut stall, 1.4, true, 0.0), None);
        let found = run(&mut stall, 0.2, true, 0.0).expect("stalled");
        assert!((found.driven_s - 1.5).abs() < 1e-9, "{found:?}");
        assert_eq!(found.travel_m, 0.0);
        let reason = found.to_string();
        assert!(reason.contains("counter board"), "{reason}");
    }

    #[test]
    fn a_rover_that_moves_is_not_stalled() {
        let mut stall = detector();
        // The slowest dithered crawl, half a level (0.01 m/s): 0.5 mm per step.
        assert_eq!(run(&mut stall, 10.0, true, 0.0005), None);
    }

    #[test]
    fn a_slow_start_is_not_a_stall_once_the_wheels_turn() {
        let mut stall = detector();
        assert_eq!(run(&mut stall, 1.0, true, 0.0), None);
        assert_eq!(run(&mut stall, 5.0, true, 0.004), None);
    }

    #[test]
    fn stopping_starts_the_time_again() {
        let mut stall = detector();
        assert_eq!(run(&mut stall, 1.4, true, 0.0), None);
        assert_eq!(run(&mut stall, 10.0, false, 0.0), None);
        assert_eq!(run(&mut stall, 1.4, true, 0.0), None);
    }
}

//! The first-order low-pass filter of thesis eqs. 6.22 and 6.27.

/// `y(t+1) = nu * y(t) + (1 - nu) * x(t)` (thesis eqs. 6.22 and 6.27).
///
/// The thesis tuned `nu` for one fixed sample rate. Our loops run at configurable
/// rates and measure their real period, so `nu` is stated at a reference rate and
/// rescaled as `nu^(dt * reference_hz)`: at the reference period the step is exactly
/// the thesis's, and at any other period the filter keeps the same time constant.
#[derive(Debug, Clone, PartialEq)]
pub struct FirstOrderFilter {
    nu: f64,
    reference_hz: f64,
    state: Option<f64>,
}

impl FirstOrderFilter {
    /// A filter with constant `nu` (in [0, 1)) holding at `reference_hz`.
    pub fn new(nu: f64, reference_hz: f64) -> Self {
        Self {
            nu,
            reference_hz,
            state: None,
        }
    }

    /// Feeds one measurement taken `dt_s` after the previous one; returns the output.
    ///
    /// The first measurement initialises the state (the thesis's filter starts at
    /// rest, which would take seconds to forget a nonzero start).
    pub fn step(&mut self, dt_s: f64, measurement: f64) -> f64 {
        let next = match self.state {
            None => measurement,
            Some(previous) => {
                let nu = self.nu.powf(dt_s.max(0.0) * self.reference_hz);
                nu * previous + (1.0 - nu) * measurement
            }
        };
        self.state = Some(next);
        next
    }

    /// Starts the filter at `value`, as if it had been settled there.
    pub fn reset_to(&mut self, value: f64) {
        self.state = Some(value);
    }

    /// The current output (zero before the first measurement).
    pub fn value(&self) -> f64 {
        self.state.unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_at_the_reference_rate_follows_eq_6_22() {
        let mut filter = FirstOrderFilter::new(0.8, 20.0);
        filter.reset_to(0.0);
        // y_n = 1 - 0.8^n for a unit step.
        let outputs: Vec<f64> = (0..3).map(|_| filter.step(0.05, 1.0)).collect();
        assert!((outputs[0] - 0.2).abs() < 1e-12);
        assert!((outputs[1] - 0.36).abs() < 1e-12);
        assert!((outputs[2] - 0.488).abs() < 1e-12);
    }

    #[test]
    fn halving_the_period_keeps_the_time_constant() {
        let mut slow = FirstOrderFilter::new(0.85, 10.0);
        let mut fast = FirstOrderFilter::new(0.85, 10.0);
        slow.reset_to(0.0);
        fast.reset_to(0.0);
        let after_slow = slow.step(0.1, 1.0);
        fast.step(0.05, 1.0);
        let after_fast = fast.step(0.05, 1.0);
        assert!((after_slow - 0.15).abs() < 1e-12);
        assert!((after_fast - after_slow).abs() < 1e-12);
    }

    #[test]
    fn the_first_measurement_initialises_the_state() {
        let mut filter = FirstOrderFilter::new(0.85, 10.0);
        assert_eq!(filter.value(), 0.0);
        assert_eq!(filter.step(0.1, 0.08), 0.08);
    }
}

//! The energy the rover reports in its Updates: a model, not a measurement (the
//! rover has no fuel gauge). As the planner counts it (spec/planning.md,
//! "Semantics"), a traverse costs its length times the energy per metre and a task
//! its own energy; the thesis's rovers also pay for the time they run (section
//! 4.1.1: energy linear in time), which `per_second` adds.

use crate::config::EnergyConfig;

/// Energy left, from the distance driven, the time run and the tasks done.
#[derive(Debug, Clone, PartialEq)]
pub struct EnergyMeter {
    per_metre: f64,
    per_second: f64,
    left: f64,
    last_odometer_m: Option<f64>,
}

impl EnergyMeter {
    /// A full meter for the configured model.
    pub fn new(config: &EnergyConfig) -> Self {
        Self {
            per_metre: config.per_metre,
            per_second: config.per_second,
            left: config.initial,
            last_odometer_m: None,
        }
    }

    /// Charges `dt_s` of running and the distance since the last step, from the
    /// odometer (signed travel: reversing costs as much as driving forward).
    pub fn step(&mut self, dt_s: f64, odometer_m: f64) {
        let driven = self
            .last_odometer_m
            .replace(odometer_m)
            .map_or(0.0, |last| (odometer_m - last).abs());
        self.spend(driven * self.per_metre + dt_s.max(0.0) * self.per_second);
    }

    /// Charges a task's energy.
    pub fn charge(&mut self, energy: f64) {
        self.spend(energy);
    }

    /// Energy left, never below zero.
    pub fn left(&self) -> f64 {
        self.left
    }

    fn spend(&mut self, energy: f64) {
        if energy.is_finite() && energy > 0.0 {
            self.left = (self.left - energy).max(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_time_and_tasks_are_charged_and_the_meter_stops_at_zero() {
        let mut meter = EnergyMeter::new(&EnergyConfig {
            initial: 10.0,
            per_metre: 2.0,
            per_second: 0.5,
        });
        meter.step(0.0, 1.0); // the first reading only sets the odometer
        meter.step(2.0, 2.5); // 1.5 m and 2 s
        assert!((meter.left() - (10.0 - 3.0 - 1.0)).abs() < 1e-12);
        meter.step(0.0, 2.0); // 0.5 m reversing
        assert!((meter.left() - 5.0).abs() < 1e-12);
        meter.charge(4.0);
        meter.charge(f64::NAN);
        assert!((meter.left() - 1.0).abs() < 1e-12);
        meter.charge(3.0);
        assert_eq!(meter.left(), 0.0);
    }
}

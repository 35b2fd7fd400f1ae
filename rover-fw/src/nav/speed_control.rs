//! Speed control (thesis section 6.5.2, fig. 6.21): encoder speed through the
//! eq. 6.27 filter, the incremental proportional law of eq. 6.28, onto the servo's
//! discrete levels, optionally dithered between two levels (the remedy section
//! 6.5.3 and fig. 6.22 call for).

use super::ackermann::{Ackermann, Curvature, WHEEL_COUNT};
use super::filter::FirstOrderFilter;
use crate::config::nav::{LevelQuantiser, SpeedConfig};
use crate::drivers::sv203::SpeedLevel;

/// Share of the desired speed the filtered speed must reach after a start before
/// eq. 6.28 starts trimming the command.
const START_FRACTION: f64 = 0.9;

/// Inputs of one speed-control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedInput {
    /// Desired speed of the middle-axle centre, m/s; negative drives in reverse.
    pub desired_mps: f64,
    /// Speed measured from the encoders since the previous step, m/s, unsigned.
    pub measured_mps: f64,
    /// Commanded path curvature: outer wheels must turn faster than inner ones.
    pub curvature: Curvature,
}

/// Output of one speed-control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedOutput {
    /// Level for each drive wheel, servo order.
    pub levels: [SpeedLevel; WHEEL_COUNT],
    /// The continuous command C of eq. 6.28 for the centre, in levels.
    pub command_levels: f64,
    /// Filtered measured speed (eq. 6.27), m/s.
    pub filtered_mps: f64,
}

/// Speed controller: `step(dt, input) -> wheel levels`.
#[derive(Debug, Clone)]
pub struct SpeedController {
    config: SpeedConfig,
    filter: FirstOrderFilter,
    ackermann: Ackermann,
    command: f64,
    direction: f64,
    residue: [f64; WHEEL_COUNT],
    /// Accelerating from a stop, not yet near the desired speed.
    starting: bool,
    /// Time since the start, seconds (while `starting`).
    starting_s: f64,
}

impl SpeedController {
    /// A stopped controller.
    pub fn new(config: &SpeedConfig, ackermann: Ackermann) -> Self {
        Self {
            config: config.clone(),
            filter: FirstOrderFilter::new(config.filter_nu, config.filter_reference_hz),
            ackermann,
            command: 0.0,
            direction: 0.0,
            residue: [0.0; WHEEL_COUNT],
            starting: false,
            starting_s: 0.0,
        }
    }

    /// Forgets the command so the next step starts from a standstill.
    pub fn stop(&mut self) {
        self.command = 0.0;
        self.direction = 0.0;
        self.residue = [0.0; WHEEL_COUNT];
        self.starting = false;
        self.starting_s = 0.0;
    }

    /// One control step `dt_s` after the previous one.
    pub fn step(&mut self, dt_s: f64, input: SpeedInput) -> SpeedOutput {
        let filtered = self.filter.step(dt_s, input.measured_mps);
        let direction = input.desired_mps.signum();
        if input.desired_mps == 0.0 || direction != self.direction {
            // A stop (or a reversal) is obeyed at once, not wound down by eq. 6.28.
            self.stop();
        }
        let max = f64::from(self.config.max_level);
        if input.desired_mps != 0.0 {
            let desired = input.desired_mps.abs();
            if self.direction == 0.0 {
                // Start from the level the speed map predicts (spec: 0.02 m/s per
                // level) instead of from zero, so eq. 6.28 only trims the error.
                self.command = desired / self.config.mps_per_level;
                self.direction = direction;
                self.starting = true;
            } else if self.spinning_up(dt_s, filtered, desired) {
                // While the wheels spin up (servo line latency, servo slew and the
                // eq. 6.27 filter's lag) the error says nothing about the level:
                // adding it would wind the command up and overshoot.
            } else {
                self.starting = false;
                // Thesis eq. 6.28: the error term is added to the command.
                self.command += self.config.kp_levels_per_mps * (desired - filtered);
            }
            self.command = self.command.clamp(0.0, max);
        }
        let ratios = self.ackermann.travel_ratios(input.curvature);
        // The fastest (outer) wheel sets the limit for the whole command: clamping
        // each wheel alone would slow only the outer wheels, break the Ackermann
        // ratios and drag the wheels through the turn. Scaling the command also
        // keeps eq. 6.28 from winding up past what the outer wheels can follow.
        let fastest = ratios.iter().copied().fold(0.0, f64::max);
        if fastest > 0.0 && self.command * fastest > max {
            self.command = max / fastest;
        }
        let levels = std::array::from_fn(|i| {
            let wheel = (self.command * ratios[i]).min(max);
            SpeedLevel::clamped(self.direction as i8 * self.quantise(i, wheel))
        });
        SpeedOutput {
            levels,
            command_levels: self.direction * self.command,
            filtered_mps: filtered,
        }
    }

    /// True while the start-up hold lasts: until the filtered speed reaches
    /// [`START_FRACTION`] of the desired one, or, on terrain where the predicted
    /// level never gets there (a slope, soft ground), until
    /// `start_hold_max_s` has passed, so eq. 6.28 can make up the difference.
    fn spinning_up(&mut self, dt_s: f64, filtered: f64, desired: f64) -> bool {
        if !self.starting {
            return false;
        }
        self.starting_s += dt_s.max(0.0);
        filtered < START_FRACTION * desired && self.starting_s < self.config.start_hold_max_s
    }

    /// The thesis rounds to the nearest level, so a speed between two levels makes
    /// the loop hunt between them (thesis section 6.5.3). Dithering carries the
    /// rounding residue to the next cycle (first-order sigma-delta): the wheel
    /// alternates the two neighbouring levels and their average equals the command.
    fn quantise(&mut self, wheel: usize, level: f64) -> i8 {
        let out = match self.config.quantiser {
            LevelQuantiser::Nearest => level.round(),
            LevelQuantiser::Dither => {
                let wanted = self.residue[wheel] + level;
                let out = wanted.round().clamp(level.floor(), level.ceil());
                self.residue[wheel] = wanted - out;
                out
            }
        };
        out as i8
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nav::GeometryConfig;

    fn controller(quantiser: LevelQuantiser) -> SpeedController {
        let config = SpeedConfig {
            quantiser,
            ..SpeedConfig::default()
        };
        SpeedController::new(&config, Ackermann::new(&GeometryConfig::default()))
    }

    fn input(desired: f64, measured: f64) -> SpeedInput {
        SpeedInput {
            desired_mps: desired,
            measured_mps: measured,
            curvature: Curvature::STRAIGHT,
        }
    }

    #[test]
    fn cruise_speed_starts_at_level_four() {
        let output = controller(LevelQuantiser::Nearest).step(0.1, input(0.08, 0.0));
        assert_eq!(output.levels.map(SpeedLevel::get), [4; WHEEL_COUNT]);
    }

    #[test]
    fn eq_6_28_adds_kp_times_the_filtered_error_to_the_command() {
        let mut c = controller(LevelQuantiser::Nearest);
        c.step(0.1, input(0.08, 0.08));
        // Filter at 0.08, measurement 0.04: filtered = 0.85*0.08 + 0.15*0.04 = 0.074;
        // command = 4 + 8 * (0.08 - 0.074) = 4.048.
        let output = c.step(0.1, input(0.08, 0.04));
        assert!((output.filtered_mps - 0.074).abs() < 1e-12);
        assert!((output.command_levels - 4.048).abs() < 1e-12);
    }

    #[test]
    fn starting_from_rest_holds_the_predicted_level_until_the_wheels_are_up_to_speed() {
        let mut c = controller(LevelQuantiser::Nearest);
        c.step(0.1, input(0.08, 0.0));
        for _ in 0..5 {
            assert_eq!(c.step(0.1, input(0.08, 0.0)).command_levels, 4.0);
        }
        // Up to speed (the filter starts at the first measurement): trimming resumes.
        let mut c = controller(LevelQuantiser::Nearest);
        c.step(0.1, input(0.08, 0.08));
        let output = c.step(0.1, input(0.08, 0.075));
        assert!(output.command_levels > 4.0);
    }

    #[test]
    fn a_stop_is_obeyed_immediately() {
        let mut c = controller(LevelQuantiser::Dither);
        c.step(0.1, input(0.08, 0.0));
        assert_eq!(
            c.step(0.1, input(0.0, 0.08)).levels,
            [SpeedLevel::STOP; WHEEL_COUNT]
        );
    }

    #[test]
    fn reverse_gives_negative_levels() {
        let output = controller(LevelQuantiser::Nearest).step(0.1, input(-0.06, 0.0));
        assert_eq!(output.levels.map(SpeedLevel::get), [-3; WHEEL_COUNT]);
    }

    #[test]
    fn the_command_never_exceeds_the_safe_levels() {
        let mut c = controller(LevelQuantiser::Nearest);
        for _ in 0..50 {
            let output = c.step(0.1, input(0.12, 0.0));
            assert!(output.levels.iter().all(|l| l.get() <= 6));
        }
    }

    #[test]
    fn dithering_averages_to_a_speed_between_two_levels() {
        let mut c = controller(LevelQuantiser::Dither);
        // 0.05 m/s is level 2.5: with the measurement on target, the command stays
        // at 2.5 and the wheels alternate levels 2 and 3.
        let levels: Vec<i8> = (0..20)
            .map(|_| c.step(0.1, input(0.05, 0.05)).levels[0].get())
            .collect();
        assert!(levels.iter().all(|&l| l == 2 || l == 3), "{levels:?}");
        let mean = levels.iter().map(|&l| f64::from(l)).sum::<f64>() / levels.len() as f64;
        assert!((mean - 2.5).abs() < 0.051, "{mean}");
    }

    #[test]
    fn in_a_turn_the_outer_wheels_get_higher_levels() {
        let mut c = controller(LevelQuantiser::Nearest);
        let turn = SpeedInput {
            curvature: Curvature::from_radius_m(0.6),
            ..input(0.08, 0.0)
        };
        let levels = c.step(0.1, turn).levels.map(SpeedLevel::get);
        // Left turn at 0.6 m: middle-left runs at 0.45/0.6 of the centre, middle-right at 0.75/0.6.
        assert_eq!(levels[1], 3);
        assert_eq!(levels[4], 5);
    }

    #[test]
    fn in_a_turn_at_top_speed_every_wheel_slows_in_proportion() {
        let mut c = controller(LevelQuantiser::Nearest);
        let curvature = Curvature::from_radius_m(0.6);
        let turn = SpeedInput {
            curvature,
            ..input(0.12, 0.0)
        };
        let ratios = Ackermann::new(&GeometryConfig::default()).travel_ratios(curvature);
        let fastest = ratios.iter().copied().fold(0.0, f64::max);
        for _ in 0..20 {
            let output = c.step(0.1, turn);
            // The outer wheels run at the top level, every other wheel at its
            // Ackermann share of it: middle-left at 0.45/0.75 of middle-right.
            let expected: [i8; WHEEL_COUNT] =
                std::array::from_fn(|i| (6.0 * ratios[i] / fastest).round() as i8);
            let levels = output.levels.map(SpeedLevel::get);
            assert_eq!(levels, expected);
            assert_eq!((levels[1], levels[4]), (4, 6));
            assert!((output.command_levels - 6.0 / fastest).abs() < 1e-12);
        }
    }

    #[test]
    fn the_start_up_hold_ends_after_its_time_limit_when_the_wheels_stay_slow() {
        let mut c = controller(LevelQuantiser::Nearest);
        c.step(0.1, input(0.08, 0.0));
        // Uphill: the predicted level 4 only gives half the speed.
        for _ in 0..25 {
            assert_eq!(c.step(0.1, input(0.08, 0.04)).command_levels, 4.0);
        }
        // Past the 3 s default, eq. 6.28 raises the command to make up the speed.
        let later = (0..10)
            .map(|_| c.step(0.1, input(0.08, 0.04)).command_levels)
            .fold(0.0, f64::max);
        assert!(later > 4.5, "{later}");
    }
}

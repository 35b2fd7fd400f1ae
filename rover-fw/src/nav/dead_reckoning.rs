//! Dead reckoning (thesis section 6.4.2, eq. 6.25) from the working wheel encoders.

use std::collections::VecDeque;

use super::ackermann::{Ackermann, Curvature, WHEEL_COUNT};
use super::pose::Pose;
use crate::config::nav::OdometryConfig;

/// What the localisation loop feeds dead reckoning each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryInput {
    /// Per-wheel travel since the previous step, metres, never negative (the
    /// counters only count up); `None` for a wheel without a working encoder.
    pub wheel_travel_m: [Option<f64>; WHEEL_COUNT],
    /// Commanded drive direction: +1 forward, -1 reverse, 0 stopped (the AM9513
    /// cannot tell direction, spec/devices.md section 3).
    pub direction: f64,
    /// Commanded path curvature, used to compare inner and outer wheels fairly.
    pub curvature: Curvature,
}

/// Dead-reckoning result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadReckoningStep {
    /// The new pose.
    pub pose: Pose,
    /// Signed distance travelled by the middle-axle centre this step, metres.
    pub distance_m: f64,
    /// Wheels left out this step because they disagree with the others.
    pub excluded: [bool; WHEEL_COUNT],
    /// Wheels whose travel was used this step.
    pub working_wheels: usize,
}

/// Dead reckoning: `step(dt, heading, odometry) -> pose`.
#[derive(Debug, Clone)]
pub struct DeadReckoning {
    pose: Pose,
    ackermann: Ackermann,
    config: OdometryConfig,
    /// Recent (dt, centre-equivalent travel per wheel), newest last.
    window: VecDeque<(f64, [Option<f64>; WHEEL_COUNT])>,
    last_direction: f64,
    exclusions: [u64; WHEEL_COUNT],
}

impl DeadReckoning {
    /// Dead reckoning from `start`.
    pub fn new(start: Pose, config: &OdometryConfig, ackermann: Ackermann) -> Self {
        Self {
            pose: start,
            ackermann,
            config: config.clone(),
            window: VecDeque::new(),
            last_direction: 1.0,
            exclusions: [0; WHEEL_COUNT],
        }
    }

    /// The current pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// How many steps each wheel has been left out, in servo order.
    pub fn exclusion_counts(&self) -> [u64; WHEEL_COUNT] {
        self.exclusions
    }

    /// Advances the pose by one step ending at heading `heading_rad`.
    pub fn step(&mut self, dt_s: f64, heading_rad: f64, input: OdometryInput) -> DeadReckoningStep {
        // Each wheel's travel divided by its Ackermann travel ratio is what the
        // middle-axle centre travelled by that wheel's account.
        let ratios = self.ackermann.travel_ratios(input.curvature);
        let centre: [Option<f64>; WHEEL_COUNT] = std::array::from_fn(|i| {
            input.wheel_travel_m[i]
                .filter(|d| d.is_finite())
                .map(|d| d.max(0.0) / ratios[i])
        });
        self.remember(dt_s, centre);
        let excluded = self.disagreeing_wheels();
        let used: Vec<f64> = (0..WHEEL_COUNT)
            .filter(|&i| !excluded[i])
            .filter_map(|i| centre[i])
            .collect();
        for (count, &out) in self.exclusions.iter_mut().zip(&excluded) {
            *count += u64::from(out);
        }
        if input.direction != 0.0 {
            self.last_direction = input.direction.signum();
        }
        let travel = if used.is_empty() {
            0.0
        } else {
            used.iter().sum::<f64>() / used.len() as f64
        };
        let distance_m = self.last_direction * travel;
        // Thesis eq. 6.25: advance along the mean of the old and new headings.
        let mean_heading = (self.pose.heading + heading_rad) / 2.0;
        self.pose.x += distance_m * mean_heading.cos();
        self.pose.y += distance_m * mean_heading.sin();
        self.pose.heading = heading_rad;
        DeadReckoningStep {
            pose: self.pose,
            distance_m,
            excluded,
            working_wheels: used.len(),
        }
    }

    fn remember(&mut self, dt_s: f64, centre: [Option<f64>; WHEEL_COUNT]) {
        self.window.push_back((dt_s.max(0.0), centre));
        let mut span: f64 = self.window.iter().map(|(dt, _)| dt).sum();
        while self.window.len() > 1 && span - self.window[0].0 >= self.config.agreement_window_s {
            span -= self.window[0].0;
            self.window.pop_front();
        }
    }

    /// A wheel whose travel over the window differs from the median wheel's by more
    /// than the tolerance (a stuck encoder, a spinning or lifted wheel) is left out.
    /// Comparing over a window rather than one step keeps the one-count
    /// quantisation (1.9 mm) well inside the tolerance.
    fn disagreeing_wheels(&self) -> [bool; WHEEL_COUNT] {
        let mut totals = [None; WHEEL_COUNT];
        for (i, total) in totals.iter_mut().enumerate() {
            let mut sum = 0.0;
            let mut seen = false;
            for (_, travel) in &self.window {
                if let Some(d) = travel[i] {
                    sum += d;
                    seen = true;
                }
            }
            *total = seen.then_some(sum);
        }
        let mut known: Vec<f64> = totals.iter().flatten().copied().collect();
        if known.len() < 3 {
            // With one or two wheels there is no majority to disagree with.
            return [false; WHEEL_COUNT];
        }
        known.sort_by(f64::total_cmp);
        let n = known.len();
        let median = if n % 2 == 1 {
            known[n / 2]
        } else {
            (known[n / 2 - 1] + known[n / 2]) / 2.0
        };
        let tolerance = self.config.disagreement_abs_m + self.config.disagreement_rel * median;
        totals.map(|total| total.is_some_and(|t| (t - median).abs() > tolerance))
    }
}

/// Every wheel reporting the same `travel_m`: a helper for fakes and tests.
pub fn all_wheels(travel_m: f64) -> [Option<f64>; WHEEL_COUNT] {
    [Some(travel_m); WHEEL_COUNT]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nav::GeometryConfig;
    use crate::nav::ackermann::Wheel;

    fn reckoning() -> DeadReckoning {
        let ackermann = Ackermann::new(&GeometryConfig::default());
        DeadReckoning::new(Pose::default(), &OdometryConfig::default(), ackermann)
    }

    fn straight(travel: [Option<f64>; WHEEL_COUNT], direction: f64) -> OdometryInput {
        OdometryInput {
            wheel_travel_m: travel,
            direction,
            curvature: Curvature::STRAIGHT,
        }
    }

    #[test]
    fn eq_6_25_advances_along_the_mean_heading() {
        let mut dr = reckoning();
        let step = dr.step(
            0.05,
            std::f64::consts::FRAC_PI_2,
            straight(all_wheels(0.1), 1.0),
        );
        let mean = std::f64::consts::FRAC_PI_4;
        assert!((step.pose.x - 0.1 * mean.cos()).abs() < 1e-12);
        assert!((step.pose.y - 0.1 * mean.sin()).abs() < 1e-12);
        assert_eq!(step.working_wheels, 6);
    }

    #[test]
    fn the_commanded_direction_gives_the_sign_of_motion() {
        let mut dr = reckoning();
        dr.step(0.05, 0.0, straight(all_wheels(0.004), -1.0));
        // Stopping keeps the last direction while the wheels coast.
        let step = dr.step(0.05, 0.0, straight(all_wheels(0.001), 0.0));
        assert!((step.pose.x + 0.005).abs() < 1e-12);
    }

    #[test]
    fn a_stuck_encoder_is_flagged_and_left_out() {
        let mut dr = reckoning();
        let mut travel = all_wheels(0.004);
        travel[Wheel::MiddleRight.index()] = Some(0.0);
        let mut last = None;
        for _ in 0..20 {
            last = Some(dr.step(0.05, 0.0, straight(travel, 1.0)));
        }
        let last = last.expect("stepped");
        assert!(last.excluded[Wheel::MiddleRight.index()]);
        assert_eq!(last.working_wheels, 5);
        assert!(dr.exclusion_counts()[Wheel::MiddleRight.index()] > 0);
        // Once it is left out, the travel is the other wheels' 4 mm per step.
        assert!((last.distance_m - 0.004).abs() < 1e-12);
    }

    #[test]
    fn inner_and_outer_wheels_agree_once_scaled_by_the_turn() {
        let mut dr = reckoning();
        let curvature = Curvature::from_radius_m(0.45);
        let ratios = Ackermann::new(&GeometryConfig::default()).travel_ratios(curvature);
        let travel = std::array::from_fn(|i| Some(0.004 * ratios[i]));
        for _ in 0..20 {
            let step = dr.step(
                0.05,
                0.0,
                OdometryInput {
                    wheel_travel_m: travel,
                    direction: 1.0,
                    curvature,
                },
            );
            assert_eq!(step.excluded, [false; WHEEL_COUNT]);
            assert!((step.distance_m - 0.004).abs() < 1e-12);
        }
    }

    #[test]
    fn wheels_without_encoders_are_skipped() {
        let mut dr = reckoning();
        let travel = [Some(0.01), None, Some(0.01), None, None, None];
        let step = dr.step(0.05, 0.0, straight(travel, 1.0));
        assert_eq!(step.working_wheels, 2);
        assert!((step.pose.x - 0.01).abs() < 1e-12);
        let none = dr.step(0.05, 0.0, straight([None; WHEEL_COUNT], 1.0));
        assert_eq!(none.working_wheels, 0);
        assert_eq!(none.distance_m, 0.0);
    }
}

//! Heading estimation (thesis section 6.4.1, fig. 6.18): the gyro yaw rate filtered
//! by eq. 6.22 and integrated by the three-sample rule of eqs. 6.23-6.24 indoors,
//! the IMU's stabilised yaw outdoors.

use super::filter::FirstOrderFilter;
use crate::config::nav::{HeadingConfig, HeadingSource};

/// One IMU reading as the localisation loop sees it, in the IMU's own axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Yaw rate about the IMU's z axis, rad/s.
    pub yaw_rate_rps: f64,
    /// Gyro-stabilised yaw, rad (`None` when the source does not provide it).
    pub stabilised_yaw_rad: Option<f64>,
}

/// The heading estimate after one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingEstimate {
    /// Rover heading, rad, CCW positive, zero at start; continuous (not wrapped), so
    /// differences between steps stay meaningful across +-pi.
    pub heading_rad: f64,
    /// Filtered yaw rate in the rover's axes, rad/s (thesis eq. 6.22).
    pub rate_rps: f64,
}

/// Error raised when the configured heading source cannot be served.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum HeadingError {
    /// Outdoor mode needs a stabilised yaw that the IMU reading did not carry.
    #[error(
        "heading source is stabilised_yaw but the imu reading has no stabilised yaw - read the stabilised euler angles or set nav.heading.source = \"gyro\""
    )]
    NoStabilisedYaw,
}

/// The last sample of a completed three-sample integration (the next one's start).
#[derive(Debug, Clone, Copy)]
struct Anchor {
    t_s: f64,
    heading_rad: f64,
    rate_rps: f64,
}

/// Heading estimator: `step(dt, imu) -> heading`.
#[derive(Debug, Clone)]
pub struct HeadingEstimator {
    source: HeadingSource,
    yaw_sign: f64,
    gyro_bias: f64,
    filter: FirstOrderFilter,
    t_s: f64,
    anchor: Option<Anchor>,
    middle: Option<(f64, f64)>,
    current: HeadingEstimate,
    last_yaw: Option<f64>,
}

impl HeadingEstimator {
    /// An estimator at heading zero.
    pub fn new(config: &HeadingConfig) -> Self {
        Self {
            source: config.source,
            yaw_sign: config.imu_yaw_sign,
            gyro_bias: config.gyro_bias_rps,
            filter: FirstOrderFilter::new(config.rate_filter_nu, config.rate_filter_reference_hz),
            t_s: 0.0,
            anchor: None,
            middle: None,
            current: HeadingEstimate {
                heading_rad: 0.0,
                rate_rps: 0.0,
            },
            last_yaw: None,
        }
    }

    /// The latest estimate.
    pub fn estimate(&self) -> HeadingEstimate {
        self.current
    }

    /// Feeds one IMU reading taken `dt_s` after the previous one.
    /// A failed step changes nothing, so the caller can retry the same interval.
    pub fn step(&mut self, dt_s: f64, imu: ImuSample) -> Result<HeadingEstimate, HeadingError> {
        let yaw = match (self.source, imu.stabilised_yaw_rad) {
            (HeadingSource::StabilisedYaw, None) => return Err(HeadingError::NoStabilisedYaw),
            (HeadingSource::StabilisedYaw, yaw) => yaw,
            (HeadingSource::Gyro, _) => None,
        };
        let rate = self
            .filter
            .step(dt_s, self.yaw_sign * (imu.yaw_rate_rps - self.gyro_bias));
        self.current.rate_rps = rate;
        match yaw {
            Some(yaw) => self.follow_yaw(self.yaw_sign * yaw),
            None => self.integrate(dt_s, rate),
        }
        Ok(self.current)
    }

    /// Thesis eqs. 6.23-6.24: with a rate that does not depend on the heading,
    /// Runge-Kutta reduces to `h/6 (k1 + 4 k2 + k3)` over three samples (Simpson's
    /// rule). Integration advances two samples at a time; the sample in between
    /// gets a provisional trapezoid value, replaced when the pair completes, so
    /// errors never accumulate from the provisional step.
    fn integrate(&mut self, dt_s: f64, rate: f64) {
        if dt_s <= 0.0 {
            return;
        }
        self.t_s += dt_s;
        let t = self.t_s;
        let Some(anchor) = self.anchor else {
            self.anchor = Some(Anchor {
                t_s: t,
                heading_rad: self.current.heading_rad,
                rate_rps: rate,
            });
            return;
        };
        let Some((t_mid, rate_mid)) = self.middle else {
            self.middle = Some((t, rate));
            self.current.heading_rad =
                anchor.heading_rad + (t - anchor.t_s) * (anchor.rate_rps + rate) / 2.0;
            return;
        };
        let (h1, h2) = (t_mid - anchor.t_s, t - t_mid);
        let increment = if (0.5..=2.0).contains(&(h2 / h1)) {
            simpson_unequal(h1, h2, anchor.rate_rps, rate_mid, rate)
        } else {
            // A badly late sample: Simpson's weights go extreme, trapezoids do not.
            h1 * (anchor.rate_rps + rate_mid) / 2.0 + h2 * (rate_mid + rate) / 2.0
        };
        let heading = anchor.heading_rad + increment;
        self.anchor = Some(Anchor {
            t_s: t,
            heading_rad: heading,
            rate_rps: rate,
        });
        self.middle = None;
        self.current.heading_rad = heading;
    }

    /// Outdoors: the stabilised yaw, unwrapped and referred to the start heading
    /// (the first reading defines heading zero).
    fn follow_yaw(&mut self, yaw: f64) {
        let previous = self.last_yaw.replace(yaw).unwrap_or(yaw);
        self.current.heading_rad += wrap_angle(yaw - previous);
    }
}

/// Simpson's rule on unequal intervals `h1`, `h2`: exact for quadratics and equal to
/// `h/6 (k1 + 4 k2 + k3)` (thesis eq. 6.23) when `h1 == h2`.
fn simpson_unequal(h1: f64, h2: f64, k1: f64, k2: f64, k3: f64) -> f64 {
    let h = h1 + h2;
    h / 6.0 * ((2.0 - h2 / h1) * k1 + h * h / (h1 * h2) * k2 + (2.0 - h1 / h2) * k3)
}

/// `angle` wrapped into (-pi, pi].
pub fn wrap_angle(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let wrapped = angle - two_pi * (angle / two_pi).round();
    if wrapped <= -std::f64::consts::PI {
        wrapped + two_pi
    } else {
        wrapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gyro(rate: f64) -> ImuSample {
        ImuSample {
            yaw_rate_rps: rate,
            stabilised_yaw_rad: None,
        }
    }

    fn unfiltered() -> HeadingConfig {
        HeadingConfig {
            rate_filter_nu: 0.0,
            imu_yaw_sign: 1.0,
            ..HeadingConfig::default()
        }
    }

    #[test]
    fn simpson_weights_reduce_to_eq_6_23_on_equal_steps() {
        // h = 0.1: 0.1/6 * (1 + 4*2 + 3) = 0.2
        assert!((simpson_unequal(0.05, 0.05, 1.0, 2.0, 3.0) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn integrating_a_quadratic_rate_is_exact_at_every_second_sample() {
        let mut estimator = HeadingEstimator::new(&unfiltered());
        let dt = 0.05;
        // rate(t) = 3 t^2, heading(t) = t^3 - t0^3 with t0 the first sample's time.
        let mut t = dt;
        estimator.step(dt, gyro(3.0 * t * t)).expect("gyro");
        let t0 = t;
        for n in 1..=40 {
            t += dt;
            let estimate = estimator.step(dt, gyro(3.0 * t * t)).expect("gyro");
            if n % 2 == 0 {
                let exact = t.powi(3) - t0.powi(3);
                assert!((estimate.heading_rad - exact).abs() < 1e-9, "n={n}");
            }
        }
    }

    #[test]
    fn a_constant_rate_integrates_to_rate_times_time_on_uneven_steps() {
        let mut estimator = HeadingEstimator::new(&unfiltered());
        estimator.step(0.05, gyro(0.5)).expect("gyro");
        let mut elapsed = 0.0;
        for dt in [0.04, 0.06, 0.05, 0.05, 0.2, 0.05] {
            elapsed += dt;
            let estimate = estimator.step(dt, gyro(0.5)).expect("gyro");
            assert!((estimate.heading_rad - 0.5 * elapsed).abs() < 1e-12);
        }
    }

    #[test]
    fn the_reversed_imu_axis_turns_a_positive_imu_rate_clockwise() {
        let config = HeadingConfig {
            rate_filter_nu: 0.0,
            ..HeadingConfig::default()
        };
        let mut estimator = HeadingEstimator::new(&config);
        for _ in 0..21 {
            estimator.step(0.05, gyro(0.2)).expect("gyro");
        }
        assert!((estimator.estimate().heading_rad + 0.2).abs() < 1e-9);
    }

    #[test]
    fn the_rate_filter_follows_eq_6_22_with_nu_0_8() {
        let config = HeadingConfig {
            imu_yaw_sign: 1.0,
            ..HeadingConfig::default()
        };
        let mut estimator = HeadingEstimator::new(&config);
        estimator.step(0.05, gyro(0.0)).expect("gyro");
        assert!((estimator.step(0.05, gyro(1.0)).expect("gyro").rate_rps - 0.2).abs() < 1e-12);
        assert!((estimator.step(0.05, gyro(1.0)).expect("gyro").rate_rps - 0.36).abs() < 1e-12);
    }

    #[test]
    fn outdoors_the_stabilised_yaw_is_unwrapped_relative_to_the_start() {
        let config = HeadingConfig {
            source: HeadingSource::StabilisedYaw,
            ..HeadingConfig::default()
        };
        let mut estimator = HeadingEstimator::new(&config);
        let reading = |yaw: f64| ImuSample {
            yaw_rate_rps: 0.0,
            stabilised_yaw_rad: Some(yaw),
        };
        // IMU yaw is reversed: the IMU going from -3.0 through -pi to +3.0 is the
        // rover turning CCW past +pi relative to a start at IMU yaw 2.9.
        estimator.step(0.05, reading(2.9)).expect("yaw");
        estimator.step(0.05, reading(3.1)).expect("yaw");
        let estimate = estimator.step(0.05, reading(-3.1)).expect("yaw");
        let expected = -(0.2 + (std::f64::consts::TAU - 6.2));
        assert!(
            (estimate.heading_rad - expected).abs() < 1e-9,
            "{}",
            estimate.heading_rad
        );
    }

    #[test]
    fn outdoors_without_stabilised_yaw_is_an_error() {
        let config = HeadingConfig {
            source: HeadingSource::StabilisedYaw,
            ..HeadingConfig::default()
        };
        let mut estimator = HeadingEstimator::new(&config);
        assert_eq!(
            estimator.step(0.05, gyro(0.0)),
            Err(HeadingError::NoStabilisedYaw)
        );
        // The failed step left the rate filter alone.
        assert_eq!(estimator.estimate().rate_rps, 0.0);
        let failed = estimator.step(0.05, gyro(1.0));
        assert_eq!(failed, Err(HeadingError::NoStabilisedYaw));
        assert_eq!(estimator.estimate().rate_rps, 0.0);
    }

    #[test]
    fn the_configured_gyro_bias_is_removed_in_the_imu_axes() {
        let config = HeadingConfig {
            rate_filter_nu: 0.0,
            gyro_bias_rps: 0.004,
            ..HeadingConfig::default()
        };
        let mut estimator = HeadingEstimator::new(&config);
        for _ in 0..41 {
            estimator.step(0.05, gyro(0.004)).expect("gyro");
        }
        assert!(estimator.estimate().heading_rad.abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_maps_into_minus_pi_to_pi() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}

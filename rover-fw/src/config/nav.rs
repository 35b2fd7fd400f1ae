//! Lab-tunable navigation settings: the `[nav]` table of the rover's TOML config.
//!
//! Every default comes from the thesis (chapter 6) or from `spec/devices.md`; each
//! value is checked by [`NavConfig::validate`] (rows in [`super::validation`])
//! with an error naming its key.

use serde::Deserialize;

/// Lab-tunable navigation settings, the `[nav]` table of the rover's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    /// Localisation loop rate, Hz (thesis: 20 Hz).
    pub localisation_hz: f64,
    /// Goal-management loop rate, Hz (thesis: 20 Hz).
    pub goal_hz: f64,
    /// Control loop rate, Hz (thesis: 10 Hz, limited by the servo line).
    pub control_hz: f64,
    /// Consecutive failed hardware reads or writes in one loop that trigger the
    /// failsafe stop.
    pub failsafe_after_errors: u32,
    /// A loop that overruns its period in every cycle for this long triggers the
    /// failsafe stop, s.
    pub overrun_limit_s: f64,
    /// Heading estimation (thesis section 6.4.1).
    pub heading: HeadingConfig,
    /// Wheel odometry and dead reckoning (thesis section 6.4.2).
    pub odometry: OdometryConfig,
    /// Rover geometry (spec/devices.md, "Rover geometry").
    pub geometry: GeometryConfig,
    /// Position controller (thesis section 6.5.1).
    pub position: PositionConfig,
    /// Speed controller (thesis section 6.5.2, eqs. 6.27-6.28).
    pub speed: SpeedConfig,
    /// Goal management (thesis section 6.6.2).
    pub goal: GoalConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            localisation_hz: 20.0,
            goal_hz: 20.0,
            control_hz: 10.0,
            failsafe_after_errors: 5,
            overrun_limit_s: 2.0,
            heading: HeadingConfig::default(),
            odometry: OdometryConfig::default(),
            geometry: GeometryConfig::default(),
            position: PositionConfig::default(),
            speed: SpeedConfig::default(),
            goal: GoalConfig::default(),
        }
    }
}

/// Where the heading comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSource {
    /// Indoors: integrate the filtered gyro yaw rate (magnetometer unusable).
    Gyro,
    /// Outdoors: the IMU's gyro-stabilised (magnetometer-referenced) yaw.
    StabilisedYaw,
}

/// Heading estimation settings (thesis section 6.4.1).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadingConfig {
    /// Gyro integration indoors or stabilised yaw outdoors.
    pub source: HeadingSource,
    /// Yaw-rate filter constant nu of thesis eq. 6.22 (thesis: 0.8).
    pub rate_filter_nu: f64,
    /// Sample rate at which `rate_filter_nu` holds, Hz; at other rates the filter
    /// keeps the same time constant.
    pub rate_filter_reference_hz: f64,
    /// +1 or -1: the IMU's yaw axis relative to the rover's (ours is mounted
    /// reversed, spec/devices.md "Mounting"). Not read from `[nav]`: the rover
    /// config fills it from `[imu] yaw_sign`, the one place it is configured.
    #[serde(skip)]
    pub imu_yaw_sign: f64,
    /// Gyro yaw-rate bias in the IMU's axes, rad/s, subtracted before filtering;
    /// replaced by the standstill calibration when that is enabled.
    pub gyro_bias_rps: f64,
    /// Standstill before driving during which the gyro bias is measured, seconds
    /// (0 disables it). A 0.004 rad/s bias is 0.8 rad of heading after 200 s.
    pub bias_calibration_s: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            source: HeadingSource::Gyro,
            rate_filter_nu: 0.8,
            rate_filter_reference_hz: 20.0,
            imu_yaw_sign: -1.0,
            gyro_bias_rps: 0.0,
            bias_calibration_s: 2.0,
        }
    }
}

/// Wheel odometry settings (thesis eq. 6.25 and spec/devices.md section 3).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// Wheel travel per encoder count, metres (150 counts per 89 mm wheel turn).
    pub metres_per_count: f64,
    /// Window over which wheels are compared with each other, seconds.
    pub agreement_window_s: f64,
    /// A wheel is left out when its travel over the window differs from the
    /// median by more than this, metres ...
    pub disagreement_abs_m: f64,
    /// ... plus this fraction of the median travel.
    pub disagreement_rel: f64,
    /// Wheels driven (a non-zero command) this long with less than
    /// `stall_travel_m` of measured travel stop the rover: the encoders have
    /// stopped counting (a dead counter board, lost encoder power), seconds.
    pub stall_after_s: f64,
    /// Least travel the encoders must measure over `stall_after_s` of driving,
    /// metres (a few counts).
    pub stall_travel_m: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            metres_per_count: 0.001_866,
            agreement_window_s: 1.0,
            disagreement_abs_m: 0.012,
            disagreement_rel: 0.25,
            // Spin-up after a start (servo line latency, slew) is well under a
            // second; at cruise speed 1.5 s is 12 cm, 64 counts.
            stall_after_s: 1.5,
            stall_travel_m: 0.005,
        }
    }
}

/// Rover geometry (spec/devices.md, "Rover geometry and calibration").
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometryConfig {
    /// Distance from the middle axle to the front (and rear) axle, metres.
    pub axle_spacing_m: f64,
    /// Distance between left and right wheels, metres.
    pub track_m: f64,
    /// Smallest turning radius the steering allows, metres.
    pub min_turn_radius_m: f64,
}

impl Default for GeometryConfig {
    fn default() -> Self {
        Self {
            axle_spacing_m: 0.18,
            track_m: 0.30,
            min_turn_radius_m: 0.45,
        }
    }
}

/// Position controller settings (thesis section 6.5.1).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PositionConfig {
    /// Largest radius the bisection searches, metres (thesis: 4.00 m).
    pub max_search_radius_m: f64,
    /// Bisection iterations (thesis: ten).
    pub bisection_iterations: u32,
    /// Drive straight when the fitted circle is wider than the search range,
    /// instead of the thesis's saturation at 4.00 m.
    pub straight_beyond_max_radius: bool,
    /// Turn at the minimum radius towards a waypoint behind the rover, instead of
    /// the thesis's tangent circle through it (a loop up to 4 m wide).
    pub tightest_when_behind: bool,
    /// A waypoint counts as reachable only if its tangent circle is at least this
    /// many minimum radii wide (1.0: the thesis's test); the margin absorbs servo
    /// latency and turn slip, which otherwise leave the rover orbiting a waypoint.
    pub approach_margin: f64,
}

impl Default for PositionConfig {
    fn default() -> Self {
        Self {
            max_search_radius_m: 4.0,
            bisection_iterations: 10,
            straight_beyond_max_radius: true,
            tightest_when_behind: true,
            approach_margin: 1.25,
        }
    }
}

/// How the continuous speed command becomes a discrete servo level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LevelQuantiser {
    /// The thesis's plain P control: the nearest level.
    Nearest,
    /// Alternate two neighbouring levels so the average matches the command.
    Dither,
}

/// Speed controller settings (thesis eqs. 6.27-6.28).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpeedConfig {
    /// Encoder-speed filter constant nu of thesis eq. 6.27 (thesis: 0.85).
    pub filter_nu: f64,
    /// Sample rate at which `filter_nu` holds, Hz (the thesis's 10 Hz loop).
    pub filter_reference_hz: f64,
    /// Proportional gain of eq. 6.28, servo levels added per (m/s) of error per cycle.
    pub kp_levels_per_mps: f64,
    /// Nearest level (thesis) or dithering between neighbouring levels.
    pub quantiser: LevelQuantiser,
    /// Highest speed level the controller may command (six are safe, spec); at
    /// most `sv203.max_safe_level` unless `sv203.allow_unsafe_speed` is set.
    pub max_level: u8,
    /// Wheel rim speed per servo level, m/s (spec: 0.02).
    pub mps_per_level: f64,
    /// Longest hold of the predicted level after a start, seconds: eq. 6.28
    /// trims the command once the wheels are near the desired speed or after
    /// this long, whichever comes first (on a slope the predicted level may
    /// never get them there).
    pub start_hold_max_s: f64,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        Self {
            filter_nu: 0.85,
            filter_reference_hz: 10.0,
            kp_levels_per_mps: 8.0,
            quantiser: LevelQuantiser::Dither,
            max_level: 6,
            mps_per_level: 0.02,
            // The eq. 6.27 filter alone takes 1.4 s to show 90 % of a speed
            // step at 10 Hz; servo latency and slew add a few tenths.
            start_hold_max_s: 3.0,
        }
    }
}

/// Goal management settings (thesis section 6.6.2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GoalConfig {
    /// A waypoint is reached within this distance, metres.
    pub reach_radius_m: f64,
    /// Spacing of the points a sparse path is filled in with (thesis: ~15 cm).
    pub waypoint_spacing_m: f64,
    /// Speed schedule for waypoints in free space, m/s (thesis: 0.08).
    pub cruise_speed_mps: f64,
    /// Skip a waypoint when the one after it is closer (thesis section 6.6.2).
    pub skip_when_next_closer: bool,
    /// Skip a waypoint that lies inside a minimum-radius turning circle.
    pub skip_unreachable: bool,
    /// Control steers for the first filled-in waypoint at least this far ahead,
    /// metres (0: the current waypoint, as in the thesis).
    pub lookahead_m: f64,
}

impl Default for GoalConfig {
    fn default() -> Self {
        Self {
            reach_radius_m: 0.10,
            waypoint_spacing_m: 0.15,
            cruise_speed_mps: 0.08,
            skip_when_next_closer: true,
            skip_unreachable: true,
            lookahead_m: 0.45,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_thesis() {
        let config = NavConfig::default();
        config.validate().expect("the defaults are valid");
        assert_eq!(config.heading.rate_filter_nu, 0.8);
        assert_eq!(config.speed.filter_nu, 0.85);
        assert_eq!(config.position.bisection_iterations, 10);
    }

    #[test]
    fn a_partial_nav_table_keeps_defaults_for_missing_keys() {
        let text = "control_hz = 20.0\n[speed]\nquantiser = \"nearest\"\n[heading]\nsource = \"stabilised_yaw\"\n";
        let config: NavConfig = toml::from_str(text).expect("valid toml");
        assert_eq!(config.control_hz, 20.0);
        assert_eq!(config.speed.quantiser, LevelQuantiser::Nearest);
        assert_eq!(config.heading.source, HeadingSource::StabilisedYaw);
        assert_eq!(config.goal, GoalConfig::default());
    }

    #[test]
    fn an_unknown_key_is_rejected_by_name() {
        let err = toml::from_str::<NavConfig>("[speed]\nkp = 3.0\n").expect_err("unknown key");
        assert!(err.to_string().contains("kp"), "{err}");
    }

    #[test]
    fn validation_names_the_offending_key() {
        let mut config = NavConfig::default();
        config.heading.imu_yaw_sign = 0.5;
        let err = config.validate().expect_err("bad sign");
        assert!(
            err.to_string().contains("nav.heading.imu_yaw_sign"),
            "{err}"
        );
        let mut config = NavConfig::default();
        config.goal.cruise_speed_mps = 0.5;
        assert!(config.validate().is_err());
    }

    #[test]
    fn a_stall_travel_a_normal_drive_could_fall_below_is_refused() {
        let mut config = NavConfig::default();
        config.goal.cruise_speed_mps = 0.005;
        let err = config.validate().expect_err("stall travel too large");
        assert!(
            err.to_string().contains("nav.odometry.stall_travel_m"),
            "{err}"
        );
        let mut config = NavConfig::default();
        config.odometry.stall_after_s = 0.0;
        let err = config.validate().expect_err("no stall time");
        assert!(
            err.to_string().contains("nav.odometry.stall_after_s"),
            "{err}"
        );
    }

    #[test]
    fn a_start_hold_past_thirty_seconds_is_refused() {
        let mut config = NavConfig::default();
        config.speed.start_hold_max_s = 45.0;
        let err = config.validate().expect_err("hold too long");
        assert!(
            err.to_string().contains("nav.speed.start_hold_max_s"),
            "{err}"
        );
    }
}

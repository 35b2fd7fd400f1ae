//! `[navigation]`: the vision-map-plan loop of thesis chapter 6 (what a Goto goes
//! through when the rover has two cameras), and `[navigation.cameras]`, where the
//! stereo pair sits on the rover and how its pan-tilt servos turn it. The values are
//! checked by [`super::validation`].

use std::path::PathBuf;

use serde::Deserialize;

/// `[navigation]`: the navigation loop's rate, the obstacle model, the map's
/// safety margin and the planner's time limit.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigationConfig {
    /// Whether a Goto goes through the navigation loop when the rover has cameras;
    /// false drives the straight line to the goal, as without cameras.
    pub enabled: bool,
    /// Navigation cycles per second (thesis 6: 2-5 Hz).
    pub rate_hz: f64,
    /// The obstacle model file; without it the model built into the firmware.
    pub model: Option<PathBuf>,
    /// Safety margin around obstacles, map cells (thesis Figure 6.17: 4 = 20 cm).
    pub margin_cells: u32,
    /// Map cell side, metres (thesis: 0.05).
    pub cell_m: f64,
    /// Time one re-plan may take, ms; then the best partial path is driven.
    pub plan_time_limit_ms: u32,
    /// How far the planned path may stray from the box around the rover and its
    /// goal, metres (the planning window's margin).
    pub detour_m: f64,
    /// Ground beyond this distance from a camera is not mapped, metres.
    pub max_range_m: f64,
    /// Consecutive-cell adjustment (thesis 6.2.3): factor per cell up a run of
    /// obstacle cells in an image column (1 turns it off).
    pub run_decay: f32,
    /// Value the far cells of a run tend to. Below the model's threshold, the
    /// ground "behind" an obstacle (where its side projects to) is soon free on the
    /// map, not an obstacle that blocks the goal until seen from elsewhere.
    pub run_floor: f32,
    /// Speed on path stretches over cells no camera has seen yet, m/s: the path is
    /// driven slowly there and re-planned as they become known.
    pub unknown_speed_mps: f64,
    /// Speed where the path passes near an obstacle, m/s.
    pub slow_speed_mps: f64,
    /// Cycles in a row without a path (or without progress) before a Goto fails.
    pub give_up_cycles: u32,
    /// Pan servo position while navigating (128 looks straight ahead).
    pub pan_position: u8,
    /// Tilt servo position while navigating (hal-sim's mount: 128 is 20 degrees
    /// down, the ground from about half a metre ahead to the range).
    pub tilt_position: u8,
    /// The stereo pair.
    pub cameras: StereoCamerasConfig,
}

impl Default for NavigationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 3.0,
            model: None,
            margin_cells: 4,
            cell_m: 0.05,
            plan_time_limit_ms: 250,
            detour_m: 1.5,
            max_range_m: 2.5,
            run_decay: 0.3,
            run_floor: 0.3,
            unknown_speed_mps: 0.05,
            slow_speed_mps: 0.05,
            give_up_cycles: 6,
            pan_position: 128,
            tilt_position: 128,
            cameras: StereoCamerasConfig::default(),
        }
    }
}

/// `[navigation.cameras]`: the pair's geometry (calibration) and its servos.
/// Defaults are hal-sim's mount.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoCamerasConfig {
    /// Height of the focal points above the ground, metres.
    pub height_m: f64,
    /// Pan axis ahead of the rover's reference point, metres.
    pub forward_m: f64,
    /// Distance between the two cameras, metres.
    pub baseline_m: f64,
    /// Focal length at the frames' size, pixels.
    pub focal_px: f64,
    /// Tilt at servo position 128, degrees below the horizon negative.
    pub tilt_neutral_deg: f64,
    /// Pan and tilt servo counts per degree.
    pub counts_per_degree: f64,
    /// The right camera's V4L2 device (camera.path is the left one); hal-sim's
    /// control socket serves both.
    pub right_path: Option<PathBuf>,
}

impl Default for StereoCamerasConfig {
    fn default() -> Self {
        Self {
            height_m: 0.45,
            forward_m: 0.10,
            baseline_m: 0.12,
            focal_px: 500.0,
            tilt_neutral_deg: -20.0,
            counts_per_degree: 1.411,
            right_path: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    const ROVER_TOML: &str = include_str!("../../rover.toml");
    const SIM_TOML: &str = include_str!("../../examples/sim.toml");
    const DEPLOY_TOML: &str = include_str!("../../deploy/rover.toml");

    #[test]
    fn the_example_configs_document_the_navigation_defaults() {
        let config = Config::parse(ROVER_TOML).expect("valid");
        assert_eq!(config.navigation, NavigationConfig::default());
        let sim = Config::parse(SIM_TOML).expect("valid");
        assert_eq!(sim.navigation, NavigationConfig::default());
        let deploy = Config::parse(DEPLOY_TOML).expect("valid");
        assert!(deploy.navigation.enabled);
    }

    #[test]
    fn a_navigation_value_outside_its_range_is_refused_by_name() {
        assert!(SIM_TOML.contains("[navigation]\n"));
        let cases = [
            ("rate_hz = 0.0", "navigation.rate_hz"),
            ("rate_hz = nan", "navigation.rate_hz"),
            ("rate_hz = 1e9", "navigation.rate_hz"),
            ("margin_cells = 1000", "navigation.margin_cells"),
            ("plan_time_limit_ms = 0", "navigation.plan_time_limit_ms"),
            ("detour_m = inf", "navigation.detour_m"),
            ("unknown_speed_mps = 5.0", "navigation.unknown_speed_mps"),
            ("slow_speed_mps = 0.0", "navigation.slow_speed_mps"),
            ("give_up_cycles = 0", "navigation.give_up_cycles"),
            ("tilt_position = 0", "navigation.tilt_position"),
            ("model = \"\"", "navigation.model"),
            ("cameras.focal_px = -1.0", "navigation.cameras.focal_px"),
            ("cameras.height_m = 0.0", "navigation.cameras.height_m"),
        ];
        for (extra, key) in cases {
            let text = SIM_TOML.replace("[navigation]\n", &format!("[navigation]\n{extra}\n"));
            match Config::parse(&text) {
                Ok(_) => panic!("accepted: {extra}"),
                Err(err) => assert!(err.to_string().contains(key), "{extra}: {err}"),
            }
        }
        let ok = SIM_TOML.replace("[navigation]\n", "[navigation]\nrate_hz = 5.0\n");
        let config = Config::parse(&ok).expect("in range");
        assert_eq!(config.navigation.rate_hz, 5.0);
    }
}

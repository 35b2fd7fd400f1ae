//! The rover's configuration file (`rover.toml`): device paths, baud rates, the
//! servo map and calibration ([`devices`]), the navigation table `[nav]`
//! ([`nav`]), and what `rover-fw run` needs as a mission agent: `[agent]`,
//! `[link]`, `[energy]`, `[tasks.NAME]` and `[camera]` ([`agent`]), and the
//! navigation loop's `[navigation]` ([`navigation`]).
//!
//! Every key is checked at load ([`validation`]); an error names the key and what
//! to put there. Device paths that are relative are taken relative to a device
//! directory when one is given (`--device-dir`, for hal-sim's ptys), else to the
//! working directory.

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub mod agent;
pub mod devices;
mod exact;
pub mod nav;
pub mod navigation;
pub mod validation;

pub use agent::{
    AgentConfig, CameraBackend, CameraConfig, Endpoint, EnergyConfig, LinkConfig, TaskConfig,
    TaskKind,
};
pub use devices::{
    CounterBackend, CounterConfig, DriveCalibrationConfig, ImuConfig, ServoLineConfig, ServoMap,
    SteeringCalibrationConfig,
};
pub use nav::NavConfig;
pub use navigation::{NavigationConfig, StereoCamerasConfig};
pub use validation::Problem;

/// A config that could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// File asked for.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed, a key is unknown or has the wrong type.
    #[error("config {path}: {error}")]
    Parse {
        /// File read.
        path: PathBuf,
        /// The parser's error, which names the key and line.
        error: toml::de::Error,
    },
    /// A value is outside what the hardware accepts.
    #[error("config key `{key}`: {problem}")]
    Invalid {
        /// Dotted key path, with the index of a list entry (`counter.wheels[5]`).
        key: String,
        /// What is wrong and what to use instead.
        problem: Problem,
    },
}

/// The whole configuration of one rover.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The SV203 servo boards' serial line.
    pub sv203: ServoLineConfig,
    /// The 3DM-GX1 IMU.
    pub imu: ImuConfig,
    /// The AM9513A counter board.
    pub counter: CounterConfig,
    /// Navigation loops and controllers (documented by [`NavConfig`]).
    #[serde(default)]
    pub nav: NavConfig,
    /// The rover as the mission knows it (`rover-fw run`).
    #[serde(default)]
    pub agent: AgentConfig,
    /// The link to the base station (`rover-fw run`).
    #[serde(default)]
    pub link: LinkConfig,
    /// The energy model of the Updates (`rover-fw run`).
    #[serde(default)]
    pub energy: EnergyConfig,
    /// What each task type does, by its upper-case name (`rover-fw run`); without
    /// the table, the two picture tasks run the picture routine.
    #[serde(default = "agent::default_tasks")]
    pub tasks: std::collections::BTreeMap<String, TaskConfig>,
    /// The picture routine's camera (`rover-fw run`).
    #[serde(default)]
    pub camera: CameraConfig,
    /// The navigation loop a Goto goes through (`rover-fw run`, `navigate`).
    #[serde(default)]
    pub navigation: NavigationConfig,
}

impl Config {
    /// The navigation settings with the IMU's yaw sign: the IMU's mounting is a
    /// property of the IMU section, not a navigation tunable.
    pub fn nav_settings(&self) -> NavConfig {
        let mut nav = self.nav.clone();
        nav.heading.imu_yaw_sign = self.imu.yaw_sign;
        nav
    }

    /// Reads, parses and checks a config; relative device paths are joined to
    /// `device_dir` when given.
    pub fn load(path: &Path, device_dir: Option<&Path>) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut config = Self::parse(&text).map_err(|e| match e {
            ConfigError::Parse { error, .. } => ConfigError::Parse {
                path: path.to_path_buf(),
                error,
            },
            other => other,
        })?;
        if let Some(dir) = device_dir {
            config.relocate_devices(dir);
        }
        Ok(config)
    }

    /// Parses and checks config text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|error| ConfigError::Parse {
            path: PathBuf::new(),
            error,
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Makes every relative device path relative to `dir` (the camera's too, for
    /// hal-sim's control socket).
    pub fn relocate_devices(&mut self, dir: &Path) {
        for path in [
            &mut self.sv203.path,
            &mut self.imu.path,
            &mut self.counter.path,
            &mut self.camera.path,
        ] {
            if path.is_relative() {
                *path = dir.join(&*path);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drivers::counter::{Am9513, DEFAULT_MAX_COUNTS_PER_SAMPLE};
    use crate::drivers::gx1::Gx1Config;

    const ROVER_TOML: &str = include_str!("../../rover.toml");
    const SIM_TOML: &str = include_str!("../../examples/sim.toml");

    #[test]
    fn the_example_rover_config_is_exactly_the_defaults() {
        let config = Config::parse(ROVER_TOML).unwrap();
        assert_eq!(config.sv203, ServoLineConfig::default());
        assert_eq!(config.imu, ImuConfig::default());
        assert_eq!(config.counter, CounterConfig::default());
    }

    #[test]
    fn device_dir_makes_the_sim_config_point_into_the_simulator_directory() {
        let mut config = Config::parse(SIM_TOML).unwrap();
        config.relocate_devices(Path::new("run/sim"));
        assert_eq!(config.sv203.path, Path::new("run/sim/sv203"));
        assert_eq!(config.imu.path, Path::new("run/sim/gx1"));
        assert_eq!(config.counter.path, Path::new("run/sim/counter.sock"));
        assert_eq!(config.counter.backend, CounterBackend::Socket);
    }

    #[test]
    fn absolute_device_paths_are_kept_with_a_device_dir() {
        let mut config = Config::parse(ROVER_TOML).unwrap();
        config.relocate_devices(Path::new("run/sim"));
        assert_eq!(config.sv203.path, Path::new("/dev/ttyS0"));
    }

    #[test]
    fn a_misspelt_key_is_refused_with_its_name() {
        let text = SIM_TOML.replace("[imu]", "[imu]\nbaud_rate = 9600");
        let err = Config::parse(&text).unwrap_err().to_string();
        assert!(err.contains("baud_rate"), "{err}");
    }

    #[test]
    fn bad_values_name_the_key_that_holds_them() {
        let cases = [
            ("[sv203]", "[sv203]\nline_share = 2.0", "sv203.line_share"),
            ("[imu]", "[imu]\nyaw_sign = 0.5", "imu.yaw_sign"),
            (
                "[imu]",
                "[imu]\nbaud = 12345\nswitch_baud = false",
                "imu.baud",
            ),
            (
                "[counter]",
                "[counter]\nwheels = [1, 2, 3, 6, 7, 11]",
                "counter.wheels[5]",
            ),
            ("[counter]", "[counter]\nchips = 1", "counter.wheels[5]"),
            (
                "[counter]",
                "[counter]\nmax_counts_per_sample = 0",
                "counter.max_counts_per_sample",
            ),
            (
                "[imu]",
                "[imu]\nmax_frames_per_read = 0",
                "imu.max_frames_per_read",
            ),
            (
                "[imu]",
                "[imu]\nmax_frames_per_read = 1001",
                "imu.max_frames_per_read",
            ),
            (
                "[sv203]",
                "[sv203.servos]\ncamera_tilt = [1, 9]\n[sv203]",
                "sv203.servos.camera_tilt",
            ),
            (
                "[sv203]",
                "[sv203.servos]\ncamera_tilt = [1, 1]\n[sv203]",
                "sv203.servos.camera_tilt",
            ),
            (
                "[sv203]",
                "[sv203.servos]\ncamera_tilt = [3, 1]\n[sv203]",
                "sv203.servos.camera_tilt",
            ),
        ];
        for (from, to, key) in cases {
            let text = SIM_TOML.replacen(from, to, 1);
            let err = Config::parse(&text).unwrap_err().to_string();
            assert!(err.contains(key), "{to}: {err}");
        }
    }

    #[test]
    fn the_driver_limits_from_the_config_reach_the_drivers() {
        let text = SIM_TOML
            .replacen("[imu]", "[imu]\nmax_frames_per_read = 3", 1)
            .replacen("[counter]", "[counter]\nmax_counts_per_sample = 4000", 1);
        let config = Config::parse(&text).unwrap();
        assert_eq!(config.imu.driver_config().max_frames_per_read, 3);
        let board = Am9513::new(
            crate::drivers::mock::MockPorts::default(),
            config.counter.board_config(),
        );
        let wheels = config.counter.encoder_wheels(board).unwrap();
        assert_eq!(wheels.max_counts_per_sample(), 4000);
        // Left out, they are the drivers' own defaults.
        let defaults = Config::parse(SIM_TOML).unwrap();
        assert_eq!(
            defaults.imu.driver_config().max_frames_per_read,
            Gx1Config::default().max_frames_per_read
        );
        assert_eq!(
            defaults.counter.max_counts_per_sample,
            DEFAULT_MAX_COUNTS_PER_SAMPLE
        );
    }

    #[test]
    fn a_speed_limit_above_the_servo_safe_level_is_refused_by_name() {
        let text = format!("{SIM_TOML}\n[nav.speed]\nmax_level = 8\n");
        let err = Config::parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("nav.speed.max_level") && err.contains("sv203.max_safe_level = 6"),
            "{err}"
        );
        let raised = text.replacen("[sv203]", "[sv203]\nmax_safe_level = 8", 1);
        assert!(Config::parse(&raised).is_ok());
        let unsafe_allowed = text.replacen("[sv203]", "[sv203]\nallow_unsafe_speed = true", 1);
        assert!(Config::parse(&unsafe_allowed).is_ok());
    }

    #[test]
    fn the_servo_map_gives_ten_moving_servos_and_two_camera_servos() {
        let config = Config::parse(ROVER_TOML).unwrap();
        assert_eq!(config.sv203.all_servos().len(), 12);
        assert_eq!(config.sv203.drive_servos().len(), 6);
        assert_eq!(
            config.sv203.steering_servos()[0].to_string(),
            "board 2 servo 1"
        );
    }

    /// `SIM_TOML` with `table` (a TOML table header and its keys) appended.
    fn sim_with(table: &str) -> String {
        format!("{SIM_TOML}\n{table}\n")
    }

    fn error_of(text: &str) -> String {
        match Config::parse(text) {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(err) => err.to_string(),
        }
    }

    #[test]
    fn values_that_size_an_allocation_or_a_loop_are_bounded_by_name() {
        let many_boards: Vec<String> = (1..=200).map(|n| n.to_string()).collect();
        let many_boards = format!("[sv203]\nboards = [{}]", many_boards.join(", "));
        let cases = [
            // A plan is filled in with one point per spacing: 1e-9 m is 10^9
            // points a metre.
            (
                "[nav.goal]\nwaypoint_spacing_m = 1e-9",
                "nav.goal.waypoint_spacing_m",
            ),
            (
                "[nav.goal]\nwaypoint_spacing_m = 1e300",
                "nav.goal.waypoint_spacing_m",
            ),
            // The wheels' agreement window holds every step of its span.
            (
                "[nav.odometry]\nagreement_window_s = 1e9",
                "nav.odometry.agreement_window_s",
            ),
            // A loop period of 1e300 s, or a time limit past any Duration.
            ("[nav]\nlocalisation_hz = 1e-300", "nav.localisation_hz"),
            (
                "[nav.goal]\ncruise_speed_mps = 1e-300",
                "nav.goal.cruise_speed_mps",
            ),
            (
                "[nav]\nfailsafe_after_errors = 4000000000",
                "nav.failsafe_after_errors",
            ),
            // `rover-fw check` asks every listed board in turn.
            (many_boards.as_str(), "sv203.boards"),
        ];
        for (table, key) in cases {
            let text = if table.starts_with("[sv203]") {
                SIM_TOML.replacen("[sv203]", table, 1)
            } else {
                sim_with(table)
            };
            let err = error_of(&text);
            assert!(err.contains(&format!("`{key}")), "{table}: {err}");
        }
    }

    #[test]
    fn a_repeated_board_id_is_refused_naming_sv203_boards() {
        let err = error_of(&SIM_TOML.replacen("[sv203]", "[sv203]\nboards = [1, 1]", 1));
        assert!(err.contains("`sv203.boards"), "{err}");
    }

    #[test]
    fn a_negative_cruise_speed_is_refused_naming_its_own_key() {
        let err = error_of(&sim_with("[nav.goal]\ncruise_speed_mps = -1"));
        assert!(err.contains("`nav.goal.cruise_speed_mps`"), "{err}");
    }

    #[test]
    fn an_array_with_extra_values_is_refused_not_truncated() {
        let cases = [
            ("[sv203.servos]\ncamera_pan = [1, 7, 9]", "camera_pan"),
            (
                "[sv203.servos]\ndrive = [[1, 1], [1, 2], [1, 3], [1, 4], [1, 5], [1, 6], [1, 8]]",
                "drive",
            ),
            (
                "[sv203.servos]\nsteering = [[2, 1], [2, 2, 5], [2, 3], [2, 4]]",
                "steering",
            ),
            (
                "[sv203.steering]\nneutral = [128.0, 128.0, 128.0, 128.0, 1.0]",
                "neutral",
            ),
            ("[counter]\nwheels = [1, 2, 3, 4, 5, 6, 7]", "wheels"),
        ];
        for (table, key) in cases {
            let text = SIM_TOML.replacen("[counter]", "[counter_placeholder]", 1);
            let text = if table.starts_with("[counter]") {
                text.replacen("[counter_placeholder]", table, 1)
            } else {
                text.replacen("[counter_placeholder]", &format!("{table}\n[counter]"), 1)
            };
            let err = error_of(&text);
            assert!(err.contains(key), "{table}: {err}");
        }
        // Fewer values than the array holds were always refused.
        let short = SIM_TOML.replacen("[counter]", "[counter]\nwheels = [1, 2, 3]", 1);
        assert!(error_of(&short).contains("wheels"));
    }
}

//! The rover's configuration file (`rover.toml`): device paths, baud rates, the
//! servo map and calibration, plus the navigation table `[nav]`.
//!
//! Every key is checked at load; an error names the key and what to put there.
//! Device paths that are relative are taken relative to a device directory when
//! one is given (`--device-dir`, for hal-sim's ptys), else to the working directory.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::drivers::counter::{
    Am9513, Am9513Config, CounterError, CounterId, DEFAULT_MAX_COUNTS_PER_SAMPLE, EncoderConfig,
    EncoderWheels, PortIo, WHEELS,
};
use crate::drivers::gx1::{FACTORY_BAUD, FAST_BAUD, Gx1Config};
use crate::drivers::sv203::{
    BoardId, DriveCalibration, SchedulerConfig, ServoAddress, ServoId, SteeringCalibration,
    Sv203Config,
};

pub mod nav;

pub use nav::{NavConfig, NavConfigError};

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
        /// Dotted key path.
        key: String,
        /// What is wrong and what to use instead.
        problem: String,
    },
}

fn invalid(key: &str, problem: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_owned(),
        problem: problem.into(),
    }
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
}

/// `[sv203]`: the servo boards on one RS-232 line.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServoLineConfig {
    /// Serial device of the line.
    pub path: PathBuf,
    /// Baud rate (the boards' factory 9600).
    pub baud: u32,
    /// Gap after each line for the board to process it, ms.
    pub line_gap_ms: f64,
    /// How long a read (`AD`, `RR`, `RE`) waits, ms.
    pub read_timeout_ms: u32,
    /// Highest drive speed level allowed (6 of the 10 are safe).
    pub max_safe_level: u8,
    /// Allows levels above `max_safe_level` (wheels off the ground only).
    pub allow_unsafe_speed: bool,
    /// Share of the line's time the output scheduler may fill, 0..1.
    pub line_share: f64,
    /// Unchanged servo targets are re-sent with spare line time once this old, s (0: never).
    pub refresh_s: f64,
    /// Board ids on the line (jumpers), checked one by one by `rover-fw check`.
    pub boards: Vec<u8>,
    /// Which board and servo drive each function.
    pub servos: ServoMap,
    /// Steering servo calibration.
    pub steering: SteeringCalibrationConfig,
    /// Drive servo calibration.
    pub drive: DriveCalibrationConfig,
}

impl Default for ServoLineConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("/dev/ttyS0"),
            baud: 9600,
            line_gap_ms: 3.5,
            read_timeout_ms: 100,
            max_safe_level: 6,
            allow_unsafe_speed: false,
            line_share: 0.95,
            refresh_s: 1.0,
            boards: vec![1, 2],
            servos: ServoMap::default(),
            steering: SteeringCalibrationConfig::default(),
            drive: DriveCalibrationConfig::default(),
        }
    }
}

/// `[sv203.servos]`: `[board, servo]` of every servo function (devices.md §1 map).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServoMap {
    /// Drive wheels FL, ML, RL, FR, MR, RR.
    pub drive: [[u8; 2]; WHEELS],
    /// Steering FL, RL, FR, RR.
    pub steering: [[u8; 2]; 4],
    /// Camera pan.
    pub camera_pan: [u8; 2],
    /// Camera tilt.
    pub camera_tilt: [u8; 2],
}

impl Default for ServoMap {
    fn default() -> Self {
        Self {
            drive: [[1, 1], [1, 2], [1, 3], [1, 4], [1, 5], [1, 6]],
            steering: [[2, 1], [2, 2], [2, 3], [2, 4]],
            camera_pan: [1, 7],
            camera_tilt: [1, 8],
        }
    }
}

/// `[sv203.steering]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SteeringCalibrationConfig {
    /// Straight-ahead position of each steering servo (FL, RL, FR, RR), counts.
    pub neutral: [f64; 4],
    /// Counts per degree of steering.
    pub counts_per_degree: f64,
}

impl Default for SteeringCalibrationConfig {
    fn default() -> Self {
        Self {
            neutral: [128.0; 4],
            counts_per_degree: 1.411,
        }
    }
}

/// `[sv203.drive]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveCalibrationConfig {
    /// Position that stops a wheel, counts.
    pub neutral: u8,
    /// Half-width of the stop band, counts.
    pub dead_band: u8,
    /// Counts per speed level beyond the stop band.
    pub counts_per_level: u8,
    /// Rim speed per level, m/s.
    pub level_speed_mps: f64,
}

impl Default for DriveCalibrationConfig {
    fn default() -> Self {
        let d = DriveCalibration::default();
        Self {
            neutral: d.neutral,
            dead_band: d.dead_band,
            counts_per_level: d.counts_per_level,
            level_speed_mps: d.level_speed_mps,
        }
    }
}

/// `[imu]`: the 3DM-GX1.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuConfig {
    /// Serial device.
    pub path: PathBuf,
    /// Rate the rover runs the unit at (115200).
    pub baud: u32,
    /// Rate a new unit answers at (38400), tried when `baud` gets no answer.
    pub factory_baud: u32,
    /// Switch a unit found at `factory_baud` to `baud` at start-up (EEPROM word 44).
    pub switch_baud: bool,
    /// How long a reply may take, ms.
    pub reply_timeout_ms: u32,
    /// How long gyro-bias capture may take, ms.
    pub bias_timeout_ms: u32,
    /// Timer tick, ms (6.5536).
    pub tick_ms: f64,
    /// +1 if the unit's yaw axis points like the rover's, -1 if mounted opposite.
    pub yaw_sign: f64,
    /// Command streamed in continuous mode (0x31: Euler, acceleration, rate).
    pub stream_command: u8,
    /// A read gives up after this many longest replies' worth of bytes without
    /// its frame (noise or another device on the line), 1-1000.
    pub max_frames_per_read: u32,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("/dev/ttyS1"),
            baud: FAST_BAUD,
            factory_baud: FACTORY_BAUD,
            switch_baud: true,
            reply_timeout_ms: 100,
            bias_timeout_ms: 15_000,
            tick_ms: 6.5536,
            yaw_sign: -1.0,
            stream_command: crate::drivers::gx1::cmd::EULER_ACCEL_RATE,
            max_frames_per_read: Gx1Config::default().max_frames_per_read,
        }
    }
}

/// How the counter board's ports are reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CounterBackend {
    /// Linux `/dev/port` (root or CAP_SYS_RAWIO).
    DevPort,
    /// hal-sim's port-bus Unix socket.
    Socket,
}

/// `[counter]`: the Quartz-MM board.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CounterConfig {
    /// `dev-port` or `socket`.
    pub backend: CounterBackend,
    /// `/dev/port`, or the socket's path.
    pub path: PathBuf,
    /// ISA base address.
    pub base: u16,
    /// AM9513A chips fitted (1 or 2).
    pub chips: u8,
    /// Counter (1-10) wired to each wheel FL, ML, RL, FR, MR, RR.
    pub wheels: [u8; WHEELS],
    /// Wheel travel per encoder count, m.
    pub metres_per_count: f64,
    /// Socket backend: how long one port access may take, ms.
    pub timeout_ms: u32,
    /// Largest count difference one read accepts per wheel; a larger one is
    /// taken for a board reset and dropped. Raise it for a slower localisation
    /// rate or a faster rover.
    pub max_counts_per_sample: u16,
}

impl Default for CounterConfig {
    fn default() -> Self {
        Self {
            backend: CounterBackend::DevPort,
            path: PathBuf::from(crate::drivers::counter::DEV_PORT),
            base: 0x300,
            chips: 2,
            wheels: [1, 2, 3, 4, 5, 6],
            metres_per_count: 0.001_866,
            timeout_ms: 200,
            max_counts_per_sample: DEFAULT_MAX_COUNTS_PER_SAMPLE,
        }
    }
}

impl Config {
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

    /// Makes every relative device path relative to `dir`.
    pub fn relocate_devices(&mut self, dir: &Path) {
        for path in [
            &mut self.sv203.path,
            &mut self.imu.path,
            &mut self.counter.path,
        ] {
            if path.is_relative() {
                *path = dir.join(&*path);
            }
        }
    }

    /// Checks every value against what the hardware accepts.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sv203.validate()?;
        self.imu.validate()?;
        self.counter.validate()?;
        self.nav
            .validate()
            .map_err(|e| invalid("nav", e.to_string()))?;
        self.check_speed_limits()
    }

    /// The speed controller must stay within the levels the servo adapter lets
    /// through, or the first fast command fails mid-drive and stops the rover.
    fn check_speed_limits(&self) -> Result<(), ConfigError> {
        let (wanted, safe) = (self.nav.speed.max_level, self.sv203.max_safe_level);
        if wanted > safe && !self.sv203.allow_unsafe_speed {
            return Err(invalid(
                "nav.speed.max_level",
                format!(
                    "{wanted} is above sv203.max_safe_level = {safe}, and the servo boards \
                     refuse faster levels - lower nav.speed.max_level to {safe} or less"
                ),
            ));
        }
        Ok(())
    }
}

fn check_path(key: &str, path: &Path) -> Result<(), ConfigError> {
    if path.as_os_str().is_empty() {
        return Err(invalid(key, "is empty - give the device path"));
    }
    Ok(())
}

fn check_range(key: &str, value: f64, min: f64, max: f64) -> Result<(), ConfigError> {
    if !(min..=max).contains(&value) {
        return Err(invalid(key, format!("{value} is outside {min}..={max}")));
    }
    Ok(())
}

fn servo_address(key: &str, pair: [u8; 2]) -> Result<ServoAddress, ConfigError> {
    let [board, servo] = pair;
    if board == 0 {
        return Err(invalid(
            key,
            "board 0 addresses every board; give the board's own id (1-255)",
        ));
    }
    let servo =
        ServoId::new(servo).ok_or_else(|| invalid(key, format!("servo {servo} is not 1-8")))?;
    Ok(ServoAddress {
        board: BoardId(board),
        servo,
    })
}

impl ServoLineConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_path("sv203.path", &self.path)?;
        check_range("sv203.baud", f64::from(self.baud), 300.0, 115_200.0)?;
        check_range("sv203.line_gap_ms", self.line_gap_ms, 0.0, 100.0)?;
        check_range(
            "sv203.read_timeout_ms",
            f64::from(self.read_timeout_ms),
            1.0,
            10_000.0,
        )?;
        check_range(
            "sv203.max_safe_level",
            f64::from(self.max_safe_level),
            0.0,
            10.0,
        )?;
        check_range("sv203.line_share", self.line_share, 0.05, 1.0)?;
        check_range("sv203.refresh_s", self.refresh_s, 0.0, 3600.0)?;
        if self.boards.is_empty() || self.boards.contains(&0) {
            return Err(invalid(
                "sv203.boards",
                "list each board id (1-255) on the line, e.g. [1, 2]",
            ));
        }
        let mut seen = Vec::new();
        for (key, pair) in self.named_servos() {
            let address = servo_address(&key, pair)?;
            if !self.boards.contains(&pair[0]) {
                return Err(invalid(
                    &key,
                    format!("board {} is not in sv203.boards", pair[0]),
                ));
            }
            if seen.contains(&address) {
                return Err(invalid(
                    &key,
                    format!("{address} is already used by another function"),
                ));
            }
            seen.push(address);
        }
        for (i, &n) in self.steering.neutral.iter().enumerate() {
            check_range(&format!("sv203.steering.neutral[{i}]"), n, 1.0, 255.0)?;
        }
        check_range(
            "sv203.steering.counts_per_degree",
            self.steering.counts_per_degree,
            0.1,
            10.0,
        )?;
        let d = &self.drive;
        check_range("sv203.drive.neutral", f64::from(d.neutral), 1.0, 255.0)?;
        check_range(
            "sv203.drive.counts_per_level",
            f64::from(d.counts_per_level),
            1.0,
            20.0,
        )?;
        check_range("sv203.drive.dead_band", f64::from(d.dead_band), 0.0, 60.0)?;
        check_range("sv203.drive.level_speed_mps", d.level_speed_mps, 0.001, 1.0)
    }

    fn named_servos(&self) -> Vec<(String, [u8; 2])> {
        let m = &self.servos;
        let mut out: Vec<(String, [u8; 2])> = Vec::new();
        out.extend(
            m.drive
                .iter()
                .enumerate()
                .map(|(i, &p)| (format!("sv203.servos.drive[{i}]"), p)),
        );
        out.extend(
            m.steering
                .iter()
                .enumerate()
                .map(|(i, &p)| (format!("sv203.servos.steering[{i}]"), p)),
        );
        out.push(("sv203.servos.camera_pan".into(), m.camera_pan));
        out.push(("sv203.servos.camera_tilt".into(), m.camera_tilt));
        out
    }

    /// Addresses of every mapped servo (valid after load).
    pub fn all_servos(&self) -> Vec<ServoAddress> {
        self.named_servos()
            .into_iter()
            .filter_map(|(key, pair)| servo_address(&key, pair).ok())
            .collect()
    }

    /// Addresses of the drive servos, FL ML RL FR MR RR.
    pub fn drive_servos(&self) -> Vec<ServoAddress> {
        self.servos
            .drive
            .iter()
            .filter_map(|&p| servo_address("", p).ok())
            .collect()
    }

    /// Addresses of the steering servos, FL RL FR RR.
    pub fn steering_servos(&self) -> Vec<ServoAddress> {
        self.servos
            .steering
            .iter()
            .filter_map(|&p| servo_address("", p).ok())
            .collect()
    }

    /// The driver's line settings.
    pub fn driver_config(&self) -> Sv203Config {
        Sv203Config {
            baud: self.baud,
            line_gap_us: (self.line_gap_ms * 1000.0).round() as u32,
            read_timeout_us: self.read_timeout_ms.saturating_mul(1000),
            max_safe_level: self.max_safe_level,
            allow_unsafe_speed: self.allow_unsafe_speed,
            ..Sv203Config::default()
        }
    }

    /// The output scheduler's settings.
    pub fn scheduler_config(&self) -> SchedulerConfig {
        SchedulerConfig {
            line: self.driver_config(),
            line_share: self.line_share,
            refresh_s: self.refresh_s,
        }
    }

    /// Calibration of steering servo `i` (FL, RL, FR, RR).
    pub fn steering_calibration(&self, i: usize) -> SteeringCalibration {
        SteeringCalibration {
            neutral: self.steering.neutral.get(i).copied().unwrap_or(128.0),
            counts_per_degree: self.steering.counts_per_degree,
        }
    }

    /// Calibration of the drive servos.
    pub fn drive_calibration(&self) -> DriveCalibration {
        let d = &self.drive;
        DriveCalibration {
            neutral: d.neutral,
            dead_band: d.dead_band,
            counts_per_level: d.counts_per_level,
            level_speed_mps: d.level_speed_mps,
        }
    }
}

impl ImuConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_path("imu.path", &self.path)?;
        for (key, baud) in [
            ("imu.baud", self.baud),
            ("imu.factory_baud", self.factory_baud),
        ] {
            if ![9600, 19_200, 38_400, 57_600, 115_200].contains(&baud) {
                return Err(invalid(
                    key,
                    format!("{baud} is not a rate the unit supports (38400 or 115200)"),
                ));
            }
        }
        if self.switch_baud && self.baud != FAST_BAUD {
            return Err(invalid(
                "imu.switch_baud",
                "the driver can only switch a unit to 115200: set imu.baud = 115200",
            ));
        }
        check_range(
            "imu.reply_timeout_ms",
            f64::from(self.reply_timeout_ms),
            1.0,
            10_000.0,
        )?;
        check_range(
            "imu.bias_timeout_ms",
            f64::from(self.bias_timeout_ms),
            100.0,
            120_000.0,
        )?;
        check_range("imu.tick_ms", self.tick_ms, 0.01, 100.0)?;
        if self.yaw_sign != 1.0 && self.yaw_sign != -1.0 {
            return Err(invalid("imu.yaw_sign", "must be 1 or -1"));
        }
        if crate::drivers::gx1::reply_len(self.stream_command).is_none() {
            return Err(invalid(
                "imu.stream_command",
                format!("0x{:02x} is not a data command", self.stream_command),
            ));
        }
        // Below one frame no reply could ever be read; far above, noise would hold
        // a read for seconds past the reply timeout.
        check_range(
            "imu.max_frames_per_read",
            f64::from(self.max_frames_per_read),
            1.0,
            1000.0,
        )
    }

    /// The driver's settings.
    pub fn driver_config(&self) -> Gx1Config {
        Gx1Config {
            reply_timeout_us: self.reply_timeout_ms.saturating_mul(1000),
            bias_timeout_us: self.bias_timeout_ms.saturating_mul(1000),
            tick_s: self.tick_ms / 1000.0,
            max_frames_per_read: self.max_frames_per_read,
            ..Gx1Config::default()
        }
    }
}

impl CounterConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_path("counter.path", &self.path)?;
        if !(1..=2).contains(&self.chips) {
            return Err(invalid(
                "counter.chips",
                "must be 1 (5 counters) or 2 (10 counters)",
            ));
        }
        if self.base > 0x3F8 {
            return Err(invalid(
                "counter.base",
                format!(
                    "0x{:x} is past the ISA I/O range the board decodes",
                    self.base
                ),
            ));
        }
        let last = 5 * self.chips;
        for (i, &n) in self.wheels.iter().enumerate() {
            if n == 0 || n > last {
                return Err(invalid(
                    &format!("counter.wheels[{i}]"),
                    format!("counter {n} is not fitted (1-{last})"),
                ));
            }
            if self.wheels[..i].contains(&n) {
                return Err(invalid(
                    &format!("counter.wheels[{i}]"),
                    format!("counter {n} is already used"),
                ));
            }
        }
        check_range("counter.metres_per_count", self.metres_per_count, 1e-5, 1.0)?;
        check_range(
            "counter.timeout_ms",
            f64::from(self.timeout_ms),
            1.0,
            10_000.0,
        )?;
        // Zero would drop every count a moving wheel gives.
        if self.max_counts_per_sample == 0 {
            return Err(invalid(
                "counter.max_counts_per_sample",
                format!(
                    "must be at least 1 (default {DEFAULT_MAX_COUNTS_PER_SAMPLE}; 65535 accepts every difference)"
                ),
            ));
        }
        Ok(())
    }

    /// Sets up the wheel encoders on `board` with this config's counters, scale
    /// and per-read limit.
    pub fn encoder_wheels<P: PortIo>(
        &self,
        board: Am9513<P>,
    ) -> Result<EncoderWheels<P>, CounterError<P::Error>> {
        Ok(EncoderWheels::new(board, self.encoder_config())?
            .with_max_counts_per_sample(self.max_counts_per_sample))
    }

    /// The board's settings.
    pub fn board_config(&self) -> Am9513Config {
        Am9513Config {
            base: self.base,
            chips: self.chips,
            master_mode: 0,
        }
    }

    /// Counter ids and scale of the wheel encoders (valid after load).
    pub fn encoder_config(&self) -> EncoderConfig {
        let counters = self
            .wheels
            .map(|n| CounterId::new(n).unwrap_or(CounterId::FIRST));
        EncoderConfig {
            counters,
            metres_per_count: self.metres_per_count,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}

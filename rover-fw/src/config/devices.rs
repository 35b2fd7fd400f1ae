//! The device sections of the rover's config: `[sv203]` (the servo line, its
//! servo map and calibration), `[imu]` and `[counter]`, and what each gives its
//! driver. The values are checked by [`super::validation`].

use std::path::PathBuf;

use serde::Deserialize;

use super::exact;
use crate::drivers::counter::{
    Am9513, Am9513Config, CounterError, CounterId, DEFAULT_MAX_COUNTS_PER_SAMPLE, EncoderConfig,
    EncoderWheels, PortIo, WHEELS,
};
use crate::drivers::gx1::{FACTORY_BAUD, FAST_BAUD, Gx1Config};
use crate::drivers::sv203::{
    BoardId, DriveCalibration, SchedulerConfig, ServoAddress, ServoId, SteeringCalibration,
    Sv203Config,
};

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
    #[serde(deserialize_with = "exact::pairs")]
    pub drive: [[u8; 2]; WHEELS],
    /// Steering FL, RL, FR, RR.
    #[serde(deserialize_with = "exact::pairs")]
    pub steering: [[u8; 2]; 4],
    /// Camera pan.
    #[serde(deserialize_with = "exact::array")]
    pub camera_pan: [u8; 2],
    /// Camera tilt.
    #[serde(deserialize_with = "exact::array")]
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
    #[serde(deserialize_with = "exact::array")]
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
    #[serde(deserialize_with = "exact::array")]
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

/// The address of `[board, servo]`; `None` for board 0 (every board) or a
/// servo outside 1-8, which validation refuses.
pub fn servo_address([board, servo]: [u8; 2]) -> Option<ServoAddress> {
    if board == 0 {
        return None;
    }
    Some(ServoAddress {
        board: BoardId(board),
        servo: ServoId::new(servo)?,
    })
}

impl ServoLineConfig {
    /// Every servo function with its key, `[board, servo]` as configured.
    pub(super) fn named_servos(&self) -> Vec<(String, [u8; 2])> {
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
            .filter_map(|(_, pair)| servo_address(pair))
            .collect()
    }

    /// Addresses of the drive servos, FL ML RL FR MR RR.
    pub fn drive_servos(&self) -> Vec<ServoAddress> {
        self.servos
            .drive
            .iter()
            .filter_map(|&p| servo_address(p))
            .collect()
    }

    /// Addresses of the steering servos, FL RL FR RR.
    pub fn steering_servos(&self) -> Vec<ServoAddress> {
        self.servos
            .steering
            .iter()
            .filter_map(|&p| servo_address(p))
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

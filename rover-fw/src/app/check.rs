//! `rover-fw check`: open every configured device and report, per device,
//! whether it answered, what it said, and the first error with its hint.
//!
//! Nothing here moves a servo or resets a counter: servo boards are asked for
//! their positions, the IMU for its identity, the counters are latched and read.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

use super::device_error::DeviceError;
use crate::config::{Config, CounterBackend, CounterConfig, ImuConfig, ServoLineConfig};
use crate::drivers::counter::{
    Am9513, CounterId, DevPort, PortBusSocket, PortError, PortIo, Wheel,
};
use crate::drivers::gx1::{Gx1, Gx1Error};
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{BoardId, SERVO_POSITION_RAM_BASE, ServoId, Sv203};

/// Why a device did not answer the check.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CheckError {
    /// Its serial port would not open.
    #[error("{} ({device}): {error}", path.display())]
    Open {
        /// The device's name.
        device: &'static str,
        /// The port.
        path: PathBuf,
        /// Why.
        error: SerialError,
    },
    /// The simulator's port-bus socket would not connect.
    #[error("{}: {error}", path.display())]
    Connect {
        /// The socket.
        path: PathBuf,
        /// Why.
        error: PortError,
    },
    /// The device was opened but failed to answer.
    #[error(transparent)]
    Device(#[from] DeviceError),
}

/// What one device did when checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceReport {
    /// Which device (`sv203`, `imu`, `counter`).
    pub device: &'static str,
    /// Where it was looked for.
    pub path: PathBuf,
    /// Whether it answered every question.
    pub answered: bool,
    /// What it said, one fact per entry.
    pub said: Vec<String>,
    /// The first error, with its hint.
    pub error: Option<CheckError>,
}

impl DeviceReport {
    fn new(device: &'static str, path: &std::path::Path) -> Self {
        Self {
            device,
            path: path.to_path_buf(),
            answered: false,
            said: Vec::new(),
            error: None,
        }
    }

    fn fail(mut self, error: impl Into<CheckError>) -> Self {
        self.error.get_or_insert_with(|| error.into());
        self.answered = false;
        self
    }
}

impl fmt::Display for DeviceReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let state = if self.answered {
            "answered"
        } else {
            "NOT ANSWERING"
        };
        writeln!(
            f,
            "{:<8} {:<14} {}",
            self.device,
            state,
            self.path.display()
        )?;
        for line in &self.said {
            writeln!(f, "         {line}")?;
        }
        if let Some(error) = &self.error {
            writeln!(f, "         error: {error}")?;
        }
        Ok(())
    }
}

/// Checks every device of `config`, in the order servo line, IMU, counters.
pub fn check_all(config: &Config) -> Vec<DeviceReport> {
    vec![
        check_servo_line(&config.sv203),
        check_imu(&config.imu),
        check_counters(&config.counter),
    ]
}

/// Asks every board on the servo line for the positions of its eight servos.
pub fn check_servo_line(config: &ServoLineConfig) -> DeviceReport {
    let report = DeviceReport::new("sv203", &config.path);
    let port = match SerialPort::open(&config.path, config.baud) {
        Ok(port) => port,
        Err(error) => {
            return report.fail(CheckError::Open {
                device: "sv203 servo line",
                path: config.path.clone(),
                error,
            });
        }
    };
    let mut boards = Sv203::new(port, StdDelay, config.driver_config());
    let mut report = report;
    report.answered = true;
    for &id in &config.boards {
        let board = BoardId(id);
        let mut positions = Vec::new();
        for servo in ServoId::MIN..=ServoId::MAX {
            match boards.read_ram(board, SERVO_POSITION_RAM_BASE + servo) {
                Ok(p) => positions.push(p.to_string()),
                Err(e) => {
                    report = report.fail(DeviceError::from(e));
                    break;
                }
            }
        }
        if positions.len() == usize::from(ServoId::MAX) {
            report
                .said
                .push(format!("board {id}: servos 1-8 at {}", positions.join(" ")));
        } else {
            report.said.push(format!("board {id}: no answer"));
        }
    }
    report
}

/// Stops any stream and asks the IMU for firmware, serial number and gains,
/// trying the factory rate when the configured one gets no answer.
pub fn check_imu(config: &ImuConfig) -> DeviceReport {
    let mut report = DeviceReport::new("imu", &config.path);
    let mut first_error = None;
    let mut rates = vec![config.baud];
    if config.factory_baud != config.baud {
        rates.push(config.factory_baud);
    }
    for baud in rates {
        let port = match SerialPort::open(&config.path, baud) {
            Ok(port) => port,
            Err(error) => {
                return report.fail(CheckError::Open {
                    device: "3dm-gx1 imu",
                    path: config.path.clone(),
                    error,
                });
            }
        };
        let mut imu = Gx1::new(port, StdDelay, config.driver_config());
        match identify(&mut imu) {
            Ok(said) => {
                report.answered = true;
                report.said = said;
                if baud != config.baud {
                    report.said.push(format!(
                        "answered at {baud} baud, not {}: the firmware switches it at start-up (imu.switch_baud)",
                        config.baud
                    ));
                }
                return report;
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match first_error {
        Some(e) => report.fail(DeviceError::from(e)),
        None => report,
    }
}

fn identify(imu: &mut Gx1<SerialPort, StdDelay>) -> Result<Vec<String>, Gx1Error<SerialError>> {
    // A unit left streaming would bury every reply: stop it first.
    imu.stop_continuous()?;
    let firmware = imu.firmware_version()?;
    let serial = imu.serial_number()?;
    let gains = imu.read_gains()?;
    Ok(vec![
        format!("firmware {firmware}, serial number {serial}"),
        format!(
            "gain scales: gyro {}, accel {}, mag {}",
            gains.gyro, gains.accel, gains.mag
        ),
    ])
}

/// Reads the counter board's status and latches and reads every wheel counter.
pub fn check_counters(config: &CounterConfig) -> DeviceReport {
    let report = DeviceReport::new("counter", &config.path);
    match config.backend {
        CounterBackend::DevPort => match DevPort::open(&config.path) {
            Ok(bus) => read_counters(report, bus, config),
            Err(e) => report.fail(DeviceError::from(e)),
        },
        CounterBackend::Socket => {
            let timeout = Duration::from_millis(u64::from(config.timeout_ms));
            match PortBusSocket::connect(&config.path, timeout) {
                Ok(bus) => read_counters(report, bus, config),
                Err(error) => report.fail(CheckError::Connect {
                    path: config.path.clone(),
                    error,
                }),
            }
        }
    }
}

fn read_counters<P>(mut report: DeviceReport, bus: P, config: &CounterConfig) -> DeviceReport
where
    P: PortIo<Error = PortError>,
{
    let mut board = Am9513::new(bus, config.board_config());
    let counters: Vec<CounterId> = config.encoder_config().counters.to_vec();
    let mut raw = vec![0u16; counters.len()];
    let result = board.probe().and_then(|status| {
        board.sample(&counters, &mut raw)?;
        Ok(status)
    });
    match result {
        Ok(status) => {
            report.answered = true;
            report.said.push(format!("chip 1 status 0x{status:02x}"));
            let values: Vec<String> = Wheel::ALL
                .iter()
                .zip(counters.iter().zip(&raw))
                .map(|(wheel, (id, value))| format!("{wheel:?} (counter {}) {value}", id.get()))
                .collect();
            report
                .said
                .push(format!("wheel counters: {}", values.join(", ")));
            report
        }
        Err(e) => report.fail(DeviceError::from(e)),
    }
}

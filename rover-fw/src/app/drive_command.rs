//! `rover-fw drive` on real devices (or hal-sim's ptys): opens the boards the config
//! names, prepares them, drives the path and reports believed and true poses.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use crate::config::{Config, CounterBackend};
use crate::drivers::counter::{Am9513, DevPort, PortBusSocket, PortError, PortIo};
use crate::drivers::gx1::Gx1;
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{DriveCalibration, OutputScheduler, SpeedLevel, Sv203};

use super::device_error::DeviceError;
use super::drive::DriveReport;
use super::truth::query_truth;
use crate::nav::pose::Point;
use crate::runtime::adapters::{CounterOdometry, Gx1Imu, ServoActuator};
use crate::runtime::clock::SystemClock;
use crate::runtime::drive_path::{DriveError, DriveOutcome, RunMode, drive_path};
use crate::runtime::hardware::WheelOdometry;

/// Why `drive` could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriveCommandError {
    /// A device could not be opened or prepared.
    #[error("cannot prepare the {device} at {path}: {error}")]
    Device {
        /// Which device.
        device: &'static str,
        /// Its path.
        path: PathBuf,
        /// What failed.
        error: DeviceError,
    },
    /// The drive itself could not start.
    #[error(transparent)]
    Drive(#[from] DriveError),
}

fn device_error(
    device: &'static str,
    path: &Path,
    error: impl Into<DeviceError>,
) -> DriveCommandError {
    DriveCommandError::Device {
        device,
        path: path.to_owned(),
        error: error.into(),
    }
}

/// What `drive` prints last, and why the path was not completed if it was not.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSummary {
    /// The JSON report.
    pub report: DriveReport,
    /// The full outcome, with the loops' statistics.
    pub outcome: DriveOutcome,
}

/// Opens the devices of `config`, drives through `goals` and reads the truth from
/// `device_dir/control.sock` when a simulator serves one, at the start and the
/// end, reporting the end relative to the start (the believed pose's frame).
pub fn run_drive(
    config: &Config,
    device_dir: Option<&Path>,
    goals: &[Point],
) -> Result<DriveSummary, DriveCommandError> {
    let mut nav = config.nav.clone();
    // The IMU's mounting is a property of the IMU section, not a navigation tunable.
    nav.heading.imu_yaw_sign = config.imu.yaw_sign;
    let actuator = open_servos(config)?;
    let imu = open_imu(config)?;
    let control = device_dir
        .map(|dir| dir.join("control.sock"))
        .filter(|path| path.exists());
    let read_truth = |path: &Path| {
        query_truth(path, Duration::from_secs(2))
            .map_err(|err| tracing::warn!(%err, "no ground truth"))
            .ok()
    };
    // The simulator's truth is in its world frame; the believed pose is in the
    // frame the rover starts in. Where it started converts one into the other.
    let start_truth = control.as_deref().and_then(read_truth);
    let clock = Arc::new(SystemClock::new());
    // The two buses are different types; the loops take either behind one box.
    let odometry: Box<dyn WheelOdometry> = match config.counter.backend {
        CounterBackend::DevPort => {
            let bus = DevPort::open(&config.counter.path)
                .map_err(|e| device_error("counter board", &config.counter.path, e))?;
            Box::new(open_counters(config, bus)?)
        }
        CounterBackend::Socket => {
            let timeout = Duration::from_millis(u64::from(config.counter.timeout_ms));
            let bus = PortBusSocket::connect(&config.counter.path, timeout)
                .map_err(|e| device_error("counter board", &config.counter.path, e))?;
            Box::new(open_counters(config, bus)?)
        }
    };
    let outcome = drive_path(
        &nav,
        imu,
        odometry,
        actuator,
        goals,
        clock,
        RunMode::Threads,
    )?;
    let truth = start_truth.and_then(|start| {
        let now = read_truth(control.as_deref()?)?;
        Some(now.relative_to(start))
    });
    let report = DriveReport::new(&outcome, truth);
    Ok(DriveSummary { report, outcome })
}

fn open_servos(config: &Config) -> Result<ServoActuator, DriveCommandError> {
    let line = &config.sv203;
    let fail = |e: DeviceError| device_error("sv203 servo boards", &line.path, e);
    let port = SerialPort::open(&line.path, line.baud).map_err(|e| fail(e.into()))?;
    let mut boards = Sv203::new(port, StdDelay, line.driver_config());
    let scheduler =
        OutputScheduler::new::<SerialError>(line.scheduler_config(), &line.all_servos())
            .map_err(|e| fail(e.into()))?;
    let drive: DriveCalibration = line.drive_calibration();
    // Start from a known state: every wheel stopped, steering straight.
    let stop = drive.position(SpeedLevel::STOP);
    let mut moves: Vec<_> = line
        .drive_servos()
        .into_iter()
        .map(|address| (address, stop))
        .collect();
    for (i, address) in line.steering_servos().into_iter().enumerate() {
        let straight = line
            .steering_calibration(i)
            .position(crate::drivers::sv203::SteeringAngle(0.0));
        moves.push((address, straight));
    }
    boards.move_servos(&moves).map_err(|e| fail(e.into()))?;
    let steering = (0..4).map(|i| line.steering_calibration(i)).collect();
    ServoActuator::new(
        boards,
        scheduler,
        line.drive_servos(),
        line.steering_servos(),
        drive,
        steering,
    )
    .map_err(|e| fail(e.into()))
}

/// Opens the IMU at its working rate (switching it from the factory rate when the
/// config allows), reads its gain scales and captures the gyro bias at standstill.
fn open_imu(config: &Config) -> Result<Gx1Imu, DriveCommandError> {
    let c = &config.imu;
    let fail = |e: DeviceError| device_error("3dm-gx1 imu", &c.path, e);
    let open = |baud| -> Result<Gx1<SerialPort, StdDelay>, DriveCommandError> {
        let port = SerialPort::open(&c.path, baud).map_err(|e| fail(e.into()))?;
        let mut imu = Gx1::new(port, StdDelay, c.driver_config());
        imu.stop_continuous().map_err(|e| fail(e.into()))?;
        Ok(imu)
    };
    let mut imu = match open(c.baud)
        .and_then(|mut imu| imu.read_gains().map(|_| imu).map_err(|e| fail(e.into())))
    {
        Ok(imu) => imu,
        Err(first) if c.switch_baud && c.factory_baud != c.baud => {
            let mut imu = open(c.factory_baud).map_err(|_| first)?;
            imu.switch_to_115200().map_err(|e| fail(e.into()))?;
            imu.read_gains().map_err(|e| fail(e.into()))?;
            imu
        }
        Err(first) => return Err(first),
    };
    imu.capture_gyro_bias().map_err(|e| fail(e.into()))?;
    Ok(Gx1Imu::new(imu))
}

fn open_counters<P>(config: &Config, bus: P) -> Result<CounterOdometry<P>, DriveCommandError>
where
    P: PortIo<Error = PortError> + Send,
{
    let board = Am9513::new(bus, config.counter.board_config());
    let wheels = config
        .counter
        .encoder_wheels(board)
        .map_err(|e| device_error("counter board", &config.counter.path, e))?;
    Ok(CounterOdometry::new(wheels))
}

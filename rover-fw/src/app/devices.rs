//! Opens and prepares the rover's devices as the config names them, for the
//! commands that drive (`drive`, `run`): the servo line with its writer thread, the
//! IMU at its working rate with its gyro bias captured, and the wheel counters on
//! either port bus.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::config::{Config, CounterBackend};
use crate::drivers::counter::{Am9513, DevPort, PortBusSocket, PortError, PortIo};
use crate::drivers::gx1::Gx1;
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{DriveCalibration, OutputScheduler, SpeedLevel, SteeringAngle, Sv203};

use super::device_error::DeviceError;
use crate::runtime::adapters::{CounterOdometry, Gx1Imu, ServoActuator};
use crate::runtime::hardware::WheelOdometry;

/// A device that could not be opened or prepared.
#[derive(Debug, thiserror::Error)]
#[error("cannot prepare the {device} at {path}: {error}")]
pub struct OpenError {
    /// Which device.
    pub device: &'static str,
    /// Its path.
    pub path: PathBuf,
    /// What failed.
    pub error: DeviceError,
}

fn open_error(device: &'static str, path: &Path, error: impl Into<DeviceError>) -> OpenError {
    OpenError {
        device,
        path: path.to_owned(),
        error: error.into(),
    }
}

/// The three devices, ready for the navigation stack.
pub struct Devices {
    /// The drive and steering servos (and, through [`ServoActuator::line`], the
    /// camera's pan and tilt).
    pub servos: ServoActuator,
    /// The IMU.
    pub imu: Gx1Imu,
    /// The wheel encoders, on whichever port bus the config names.
    pub odometry: Box<dyn WheelOdometry>,
}

impl Devices {
    /// Opens every device of `config`, servos first (so the wheels are stopped and
    /// the steering straight before anything else takes time).
    pub fn open(config: &Config) -> Result<Self, OpenError> {
        let servos = open_servos(config)?;
        let imu = open_imu(config)?;
        let odometry = open_odometry(config)?;
        Ok(Self {
            servos,
            imu,
            odometry,
        })
    }
}

/// Opens the servo line, stops every wheel, straightens the steering and starts
/// the line's writer.
pub fn open_servos(config: &Config) -> Result<ServoActuator, OpenError> {
    let line = &config.sv203;
    let fail = |e: DeviceError| open_error("sv203 servo boards", &line.path, e);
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
        let straight = line.steering_calibration(i).position(SteeringAngle(0.0));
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
pub fn open_imu(config: &Config) -> Result<Gx1Imu, OpenError> {
    let c = &config.imu;
    let fail = |e: DeviceError| open_error("3dm-gx1 imu", &c.path, e);
    let open = |baud| -> Result<Gx1<SerialPort, StdDelay>, OpenError> {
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

/// Opens the counter board on the bus the config names and arms the wheels'
/// counters. The two buses are different types; the loops take either behind one
/// box.
pub fn open_odometry(config: &Config) -> Result<Box<dyn WheelOdometry>, OpenError> {
    let path = &config.counter.path;
    Ok(match config.counter.backend {
        CounterBackend::DevPort => {
            let bus = DevPort::open(path).map_err(|e| open_error("counter board", path, e))?;
            Box::new(open_counters(config, bus)?)
        }
        CounterBackend::Socket => {
            let timeout = Duration::from_millis(u64::from(config.counter.timeout_ms));
            let bus = PortBusSocket::connect(path, timeout)
                .map_err(|e| open_error("counter board", path, e))?;
            Box::new(open_counters(config, bus)?)
        }
    })
}

fn open_counters<P>(config: &Config, bus: P) -> Result<CounterOdometry<P>, OpenError>
where
    P: PortIo<Error = PortError> + Send,
{
    let board = Am9513::new(bus, config.counter.board_config());
    let wheels = config
        .counter
        .encoder_wheels(board)
        .map_err(|e| open_error("counter board", &config.counter.path, e))?;
    Ok(CounterOdometry::new(wheels))
}

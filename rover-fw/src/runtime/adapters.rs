//! Thin adapters from the navigation traits to the real drivers: the SV203 boards
//! through the rate-aware output scheduler and the line's writer thread, the 3DM-GX1 polled for 0x31 (stabilised
//! Euler angles, acceleration and rate), the AM9513 wheel encoders.

use crate::drivers::counter::{CounterError, EncoderWheels, PortError, PortIo, WheelCounter};
use crate::drivers::gx1::{Gx1, Gx1Error};
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{
    DriveCalibration, OutputScheduler, ServoAddress, SpeedLevel, SteeringAngle,
    SteeringCalibration, Sv203, Sv203Config, Sv203Error,
};
use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{Read, Write};

use super::servo_writer::{ServoHandle, ServoWriter};

use super::hardware::{DriveActuator, DriveCommand, HardwareError, ImuSource, WheelOdometry};
use crate::nav::ackermann::WHEEL_COUNT;
use crate::nav::heading::ImuSample;

/// What a real device did wrong, as the navigation loops see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AdapterError {
    /// The servo boards refused a command, or their line failed.
    #[error("sv203: {0}")]
    Servo(Sv203Error<SerialError>),
    /// The IMU gave no reading.
    #[error("imu: {0}")]
    Imu(Gx1Error<SerialError>),
    /// The counter board could not be read.
    #[error("counter: {0}")]
    Counter(CounterError<PortError>),
    /// The servo map given to [`ServoActuator::new`] is not six drive servos and
    /// four steering servos with a calibration each.
    #[error("servo map must name six drive and four steering servos")]
    IncompleteServoMap,
    /// The servo line's writer thread could not be started.
    #[error("cannot start the sv203 writer thread: {0:?}")]
    WriterThread(std::io::ErrorKind),
}

/// The drive and steering servos on the SV203 line, written by the line's own
/// thread ([`ServoWriter`]): [`DriveActuator::apply`] only sets targets, so the
/// control loop's period does not depend on the line.
pub struct ServoActuator<S = SerialPort, D = StdDelay>
where
    S: Read<u8> + Write<u8>,
{
    writer: ServoWriter<S, D>,
    line: ServoHandle<S, D>,
    limits: Sv203Config,
    drive_servos: Vec<ServoAddress>,
    steering_servos: Vec<ServoAddress>,
    drive: DriveCalibration,
    steering: Vec<SteeringCalibration>,
}

impl<S, D> ServoActuator<S, D>
where
    S: Read<u8> + Write<u8> + Send + 'static,
    S::Error: Copy + Send + Sync + std::fmt::Debug + 'static,
    D: DelayNs + Send + 'static,
{
    /// An actuator over `boards`, with the servo map and calibration of the config;
    /// starts the line's writer thread.
    pub fn new(
        boards: Sv203<S, D>,
        scheduler: OutputScheduler,
        drive_servos: Vec<ServoAddress>,
        steering_servos: Vec<ServoAddress>,
        drive: DriveCalibration,
        steering: Vec<SteeringCalibration>,
    ) -> Result<Self, AdapterError> {
        if drive_servos.len() != WHEEL_COUNT || steering_servos.len() != 4 || steering.len() != 4 {
            return Err(AdapterError::IncompleteServoMap);
        }
        let limits = *boards.config();
        let writer = ServoWriter::start(boards, scheduler)
            .map_err(|e| AdapterError::WriterThread(e.kind()))?;
        let line = writer.handle();
        Ok(Self {
            writer,
            line,
            limits,
            drive_servos,
            steering_servos,
            drive,
            steering,
        })
    }

    /// The line, for other servos on it (the camera's pan and tilt).
    pub fn line(&self) -> ServoHandle<S, D> {
        self.writer.handle()
    }
}

impl<S, D> DriveActuator for ServoActuator<S, D>
where
    S: Read<u8> + Write<u8> + Send + 'static,
    S::Error: Copy + Send + Sync + std::fmt::Debug + 'static,
    D: DelayNs + Send + 'static,
{
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
        let mut levels = Vec::with_capacity(WHEEL_COUNT);
        for &level in &command.wheel_levels {
            levels.push(self.limits.check_speed::<S::Error>(level).map_err(boxed)?);
        }
        self.line
            .set_targets(|scheduler| {
                for (&address, &level) in self.drive_servos.iter().zip(&levels) {
                    scheduler.set_target::<S::Error>(address, self.drive.position(level))?;
                }
                for ((&address, calibration), &angle) in self
                    .steering_servos
                    .iter()
                    .zip(&self.steering)
                    .zip(&command.steering_rad)
                {
                    // A NaN or infinite angle is refused, not sent as `M0`
                    // (pulses off).
                    scheduler.set_steering::<S::Error>(
                        address,
                        SteeringAngle(angle),
                        calibration,
                    )?;
                }
                Ok(())
            })
            .map_err(boxed)?;
        // The writer's own failures come back here, so the control loop counts
        // them and the failsafe fires on a line that stays dead.
        let health = self.line.health();
        match health.last_error {
            Some(error) if health.consecutive_failures > 0 => Err(boxed(error)),
            _ => Ok(()),
        }
    }

    fn stop_all(&mut self) -> Result<(), HardwareError> {
        // Straight to the wire, outside the scheduler's budget: stopping must not
        // wait for wire time.
        let stop = self.drive.position(SpeedLevel::STOP);
        let moves: Vec<_> = self
            .drive_servos
            .iter()
            .map(|&address| (address, stop))
            .collect();
        self.line.send_now(&moves).map_err(boxed)
    }
}

fn boxed<E>(error: Sv203Error<E>) -> HardwareError
where
    E: Send + Sync + std::fmt::Debug + 'static,
{
    Box::new(error)
}

/// The 3DM-GX1, polled once per localisation cycle (a 23-byte reply at
/// 115200 baud is 2 ms, and polling never leaves a backlog of stream frames).
pub struct Gx1Imu {
    imu: Gx1<SerialPort, StdDelay>,
}

impl Gx1Imu {
    /// Reads through `imu` (already at its working baud rate, not streaming).
    pub fn new(imu: Gx1<SerialPort, StdDelay>) -> Self {
        Self { imu }
    }
}

impl ImuSource for Gx1Imu {
    fn read(&mut self) -> Result<ImuSample, HardwareError> {
        let reading = self.imu.euler_accel_rate().map_err(AdapterError::Imu)?;
        Ok(ImuSample {
            yaw_rate_rps: reading.rate_rad_s[2],
            stabilised_yaw_rad: Some(reading.euler.yaw),
        })
    }
}

/// The wheel encoders on the counter board.
pub struct CounterOdometry<P> {
    wheels: EncoderWheels<P>,
    last_m: Option<[f64; WHEEL_COUNT]>,
}

impl<P> CounterOdometry<P> {
    /// Reads through `wheels` (set up and armed).
    pub fn new(wheels: EncoderWheels<P>) -> Self {
        Self {
            wheels,
            last_m: None,
        }
    }
}

impl<P> WheelOdometry for CounterOdometry<P>
where
    P: PortIo<Error = PortError> + Send,
{
    fn read_travel(&mut self) -> Result<[Option<f64>; WHEEL_COUNT], HardwareError> {
        let travel = self.wheels.sample().map_err(AdapterError::Counter)?;
        let previous = self.last_m.replace(travel.metres).unwrap_or(travel.metres);
        // Dead reckoning takes unsigned travel and the commanded direction, so the
        // counter's own direction bookkeeping stays at its default.
        Ok(std::array::from_fn(|i| {
            Some((travel.metres[i] - previous[i]).abs())
        }))
    }
}

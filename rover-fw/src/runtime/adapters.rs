//! Thin adapters from the navigation traits to the real drivers: the SV203 boards
//! through the rate-aware output scheduler, the 3DM-GX1 polled for 0x31 (stabilised
//! Euler angles, acceleration and rate), the AM9513 wheel encoders.

use std::time::Instant;

use crate::drivers::counter::{CounterError, EncoderWheels, PortError, PortIo, WheelCounter};
use crate::drivers::gx1::{Gx1, Gx1Error};
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{
    DriveCalibration, OutputScheduler, ServoAddress, SpeedLevel, SteeringAngle,
    SteeringCalibration, Sv203, Sv203Error,
};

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
}

/// The drive and steering servos on the SV203 line.
pub struct ServoActuator {
    boards: Sv203<SerialPort, StdDelay>,
    scheduler: OutputScheduler,
    drive_servos: Vec<ServoAddress>,
    steering_servos: Vec<ServoAddress>,
    drive: DriveCalibration,
    steering: Vec<SteeringCalibration>,
    last_step: Option<Instant>,
}

impl ServoActuator {
    /// An actuator over `boards`, with the servo map and calibration of the config.
    pub fn new(
        boards: Sv203<SerialPort, StdDelay>,
        scheduler: OutputScheduler,
        drive_servos: Vec<ServoAddress>,
        steering_servos: Vec<ServoAddress>,
        drive: DriveCalibration,
        steering: Vec<SteeringCalibration>,
    ) -> Result<Self, AdapterError> {
        if drive_servos.len() != WHEEL_COUNT || steering_servos.len() != 4 || steering.len() != 4 {
            return Err(AdapterError::IncompleteServoMap);
        }
        Ok(Self {
            boards,
            scheduler,
            drive_servos,
            steering_servos,
            drive,
            steering,
            last_step: None,
        })
    }
}

impl DriveActuator for ServoActuator {
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
        for (&address, &level) in self.drive_servos.iter().zip(&command.wheel_levels) {
            let level = self
                .boards
                .config()
                .check_speed::<SerialError>(level)
                .map_err(AdapterError::Servo)?;
            self.scheduler
                .set_target::<SerialError>(address, self.drive.position(level))
                .map_err(AdapterError::Servo)?;
        }
        for ((&address, calibration), &angle) in self
            .steering_servos
            .iter()
            .zip(&self.steering)
            .zip(&command.steering_rad)
        {
            // A NaN or infinite angle is refused, not sent as `M0` (pulses off).
            self.scheduler
                .set_steering::<SerialError>(address, SteeringAngle(angle), calibration)
                .map_err(AdapterError::Servo)?;
        }
        // The scheduler only spends the wire time this period earned, newest
        // targets first; what does not fit waits (coalesced) for the next cycle.
        let now = Instant::now();
        let dt_us = self
            .last_step
            .replace(now)
            .map_or(100_000.0, |last| (now - last).as_secs_f64() * 1e6);
        let report = self.scheduler.step(dt_us);
        for line in &report.lines {
            if let Err(e) = self.boards.send_line(line) {
                // The scheduler counted these targets as sent when it planned the
                // lines; lost on the wire, they must go out on the next step, not
                // only at the next idle-time refresh.
                self.scheduler.resend_all();
                return Err(AdapterError::Servo(e).into());
            }
        }
        Ok(())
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
        for &(address, position) in &moves {
            self.scheduler
                .set_target::<SerialError>(address, position)
                .map_err(AdapterError::Servo)?;
        }
        self.boards
            .move_servos(&moves)
            .map(drop)
            .map_err(|e| AdapterError::Servo(e).into())
    }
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

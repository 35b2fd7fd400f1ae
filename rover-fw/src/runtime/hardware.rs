//! What the navigation loops need from the hardware, as traits: the real drivers sit
//! behind thin adapters, host tests use fakes.

use crate::drivers::sv203::SpeedLevel;
use crate::nav::ackermann::WHEEL_COUNT;
use crate::nav::heading::ImuSample;

/// A complete command to the drive and steering servos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveCommand {
    /// Speed level per drive wheel, servo order (FL, ML, RL, FR, MR, RR).
    pub wheel_levels: [SpeedLevel; WHEEL_COUNT],
    /// Steering angle per steered wheel, rad, CCW positive, servo order (FL, RL, FR, RR).
    pub steering_rad: [f64; 4],
}

impl DriveCommand {
    /// Every wheel stopped, steering straight.
    pub const STOP: DriveCommand = DriveCommand {
        wheel_levels: [SpeedLevel::STOP; WHEEL_COUNT],
        steering_rad: [0.0; 4],
    };
}

/// Error type the hardware traits may return.
pub type HardwareError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Drive and steering servos (the SV203 boards on the rover).
pub trait DriveActuator: Send {
    /// Sends `command`; servos not changed since the last call may be skipped.
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError>;

    /// Stops every drive wheel at once (the failsafe path).
    fn stop_all(&mut self) -> Result<(), HardwareError>;
}

/// Wheel encoders (the AM9513 counter board on the rover).
pub trait WheelOdometry: Send {
    /// Travel of each wheel since the previous call, metres, never negative;
    /// `None` for a wheel without a working encoder.
    fn read_travel(&mut self) -> Result<[Option<f64>; WHEEL_COUNT], HardwareError>;
}

/// A boxed odometry source is one too, so a caller can pick the counter board's bus
/// at run time.
impl<T: WheelOdometry + ?Sized> WheelOdometry for Box<T> {
    fn read_travel(&mut self) -> Result<[Option<f64>; WHEEL_COUNT], HardwareError> {
        (**self).read_travel()
    }
}

/// The IMU (the 3DM-GX1 on the rover).
pub trait ImuSource: Send {
    /// The latest yaw rate and, when available, stabilised yaw, in the IMU's axes.
    fn read(&mut self) -> Result<ImuSample, HardwareError>;
}

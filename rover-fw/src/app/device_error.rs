//! What went wrong with one of the rover's devices on its real bus, whichever
//! device it was: the commands open several and report the first failure.

use crate::drivers::counter::{CounterError, PortError};
use crate::drivers::gx1::Gx1Error;
use crate::drivers::serial::SerialError;
use crate::drivers::sv203::Sv203Error;
use crate::runtime::adapters::AdapterError;

/// A failure of a device, from its driver or its adapter; the message is the
/// driver's own, with its hint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DeviceError {
    /// A serial port could not be opened or used.
    #[error(transparent)]
    Serial(#[from] SerialError),
    /// The SV203 servo boards.
    #[error(transparent)]
    Servo(#[from] Sv203Error<SerialError>),
    /// The 3DM-GX1 IMU.
    #[error(transparent)]
    Imu(#[from] Gx1Error<SerialError>),
    /// The counter board's port bus could not be opened.
    #[error(transparent)]
    PortBus(#[from] PortError),
    /// The counter board.
    #[error(transparent)]
    Counter(#[from] CounterError<PortError>),
    /// A device could not be put behind the navigation loops.
    #[error(transparent)]
    Adapter(#[from] AdapterError),
}

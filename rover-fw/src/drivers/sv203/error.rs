//! Errors of the SV203 driver.

use super::command::Command;

/// What went wrong talking to the servo boards; `E` is the serial line's error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Sv203Error<E> {
    /// The serial port itself failed.
    #[error(
        "sv203 servo line: serial port error ({0:?}) - check the cable and that the port still exists"
    )]
    Serial(E),
    /// The port did not take the bytes in time.
    #[error(
        "sv203 servo line: write did not complete in time - is another program holding the port?"
    )]
    WriteTimeout,
    /// A read got no answer.
    #[error(
        "sv203 board {board}: no answer within {timeout_ms} ms - check board power, its id jumpers and the baud rate"
    )]
    Timeout {
        /// Board asked.
        board: u8,
        /// How long the driver waited.
        timeout_ms: u32,
    },
    /// The answer was not a decimal number ended by CR.
    #[error(
        "sv203 board {board}: answer is not a decimal number ended by CR - line noise or wrong baud rate"
    )]
    BadReply {
        /// Board asked.
        board: u8,
    },
    /// A read was addressed to every board.
    #[error(
        "sv203: reads need a single board id (1-255); board 0 addresses every board and none may answer"
    )]
    BroadcastRead,
    /// A drive level above the safe limit was refused.
    #[error(
        "sv203: drive speed level {level} is above the safe limit {limit} - set sv203.allow_unsafe_speed to use it"
    )]
    UnsafeSpeed {
        /// Level asked for.
        level: u8,
        /// Highest allowed level.
        limit: u8,
    },
    /// A command argument is outside what the board accepts (the board would ignore it).
    #[error("sv203: command {command:?} has an argument the board does not accept")]
    OutOfRange {
        /// The refused command.
        command: Command,
    },
    /// The commands for one board do not fit a 20-character line.
    #[error("sv203: commands do not fit in one 20-character line - send them separately")]
    LineTooLong,
    /// A steering angle that is NaN or infinite was refused (it would map to `M0`,
    /// pulses off).
    #[error(
        "sv203: steering angle is NaN or infinite - refused rather than switching the servo's pulses off; check the steering controller's inputs"
    )]
    NonFiniteAngle,
    /// A servo not in the scheduler's map.
    #[error("sv203: {0:?} is not in the servo map - add it to sv203.servos")]
    UnknownServo(super::types::ServoAddress),
}

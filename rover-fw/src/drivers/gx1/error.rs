//! Errors of the 3DM-GX1 driver.

/// What went wrong talking to the IMU; `E` is the serial line's error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Gx1Error<E> {
    /// The serial port itself failed.
    #[error(
        "3dm-gx1 imu: serial port error ({0:?}) - check the cable and that the port still exists"
    )]
    Serial(E),
    /// No complete, valid reply arrived in time.
    #[error(
        "3dm-gx1 imu: no valid reply to command 0x{command:02x} within {timeout_ms} ms - check power and the baud rate (38400 factory, 115200 after the switch)"
    )]
    Timeout {
        /// Command sent.
        command: u8,
        /// How long the driver waited.
        timeout_ms: u32,
    },
    /// Bytes kept arriving but none of them made a valid reply.
    #[error(
        "3dm-gx1 imu: {bytes} bytes arrived without a valid reply to command 0x{command:02x} - is another device on this port, or the unit at another baud rate?"
    )]
    NoFrame {
        /// Command whose reply was awaited.
        command: u8,
        /// Bytes read before giving up.
        bytes: u32,
    },
    /// The port did not take the command in time.
    #[error("3dm-gx1 imu: command 0x{command:02x} could not be written in time")]
    WriteTimeout {
        /// Command being sent.
        command: u8,
    },
    /// A reply checked but says something the driver did not ask for.
    #[error(
        "3dm-gx1 imu: reply to 0x{command:02x} does not match the request - another program may be talking to the unit"
    )]
    UnexpectedReply {
        /// Command sent.
        command: u8,
    },
    /// A gain scale read from EEPROM is 0, which would zero that sensor's readings.
    #[error(
        "3dm-gx1 imu: gain scale in eeprom word {address} is 0 - the unit's calibration is missing or was erased; restore it before driving"
    )]
    ZeroGain {
        /// EEPROM word read (130 gyro, 230 accel, 232 mag).
        address: u16,
    },
    /// The driver has no reply layout for this command byte.
    #[error("3dm-gx1 imu: 0x{0:02x} is not a command the unit answers")]
    UnknownCommand(u8),
    /// A stream was read while the unit is not in continuous mode.
    #[error("3dm-gx1 imu: continuous mode is not running - start it first")]
    NotStreaming,
    /// The bus could not change its baud rate.
    #[error("3dm-gx1 imu: the serial port refused baud rate {baud} ({error:?})")]
    Baud {
        /// Rate asked for.
        baud: u32,
        /// What the port said.
        error: E,
    },
}

//! Microstrain 3DM-GX1 IMU, binary protocol (devices.md §2).
//!
//! Every command of the spec's table is a typed call returning SI units. Replies
//! are found with the same resynchronising [`FrameReader`] the continuous stream
//! uses, so a stray byte ahead of a reply costs nothing but a counted drop.

mod error;
pub mod frame;
mod types;

pub use error::Gx1Error;
pub use frame::{FrameReader, StreamStats, TickClock, checksum, checksum_ok, cmd, reply_len};
pub use types::{
    Euler, EulerAccelRate, FirmwareVersion, GainScales, Matrix3, Quaternion, QuaternionVectors,
    RawSensors, STANDARD_GRAVITY, Stamp, Vec3, Vectors, temperature_c,
};

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{Read, Write};

use super::nb_io::{self, Deadline, ReadFailure};
use super::serial::BaudRate;
use frame::{EEPROM_WRITE_KEY, Frame, TARE_KEY};

/// Factory baud rate.
pub const FACTORY_BAUD: u32 = 38_400;
/// The rate the rover runs the unit at.
pub const FAST_BAUD: u32 = 115_200;
/// EEPROM word holding the baud rate code.
pub const EEPROM_BAUD: u16 = 44;
/// Baud code for 115200 in [`EEPROM_BAUD`].
pub const BAUD_CODE_115200: u16 = 21;
/// EEPROM words of the gain scales.
pub const EEPROM_GAIN_GYRO: u16 = 130;
/// Accelerometer gain scale word.
pub const EEPROM_GAIN_ACCEL: u16 = 230;
/// Magnetometer gain scale word.
pub const EEPROM_GAIN_MAG: u16 = 232;

/// Settings of the IMU link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gx1Config {
    /// How long a reply may take, µs.
    pub reply_timeout_us: u32,
    /// How long gyro-bias capture may take, µs (the unit must be still for seconds).
    pub bias_timeout_us: u32,
    /// Poll interval while waiting for a polled reply, µs.
    pub poll_us: u32,
    /// Poll interval while waiting for stream frames, µs: a 0x31 frame takes 2 ms
    /// at 115200 and comes every 10 ms, so polling faster only burns CPU.
    pub stream_poll_us: u32,
    /// Time to let a stream run out after the first stop, µs.
    pub stop_settle_us: u32,
    /// Seconds per timer tick (6.5536 ms by default).
    pub tick_s: f64,
    /// A read gives up once this many longest replies' worth of bytes
    /// ([`frame::MAX_REPLY_LEN`], 31 bytes each) arrived without the frame it waits
    /// for (8). The reply timeout only runs while the line is quiet, so without
    /// this cap noise or another device streaming on the port would hold a read
    /// for ever; 8 x 31 bytes take 22 ms at 115200 and 65 ms at 38400, inside
    /// the default reply timeout, and ride out a run of corrupted stream frames.
    pub max_frames_per_read: u32,
}

impl Default for Gx1Config {
    fn default() -> Self {
        Self {
            reply_timeout_us: 100_000,
            bias_timeout_us: 15_000_000,
            poll_us: 500,
            stream_poll_us: 2_000,
            stop_settle_us: 30_000,
            tick_s: frame::DEFAULT_TICK_S,
            max_frames_per_read: 8,
        }
    }
}

/// The 3DM-GX1 on one serial line.
pub struct Gx1<S, D> {
    serial: S,
    delay: D,
    config: Gx1Config,
    gains: GainScales,
    clock: TickClock,
    /// The continuous stream being read, if one was started.
    stream: Option<FrameReader>,
    /// Bytes and frames skipped while hunting for polled replies.
    reply_stats: StreamStats,
}

impl<S, D> Gx1<S, D> {
    /// Takes the line; gains start at their defaults until [`Gx1::read_gains`].
    pub fn new(serial: S, delay: D, config: Gx1Config) -> Self {
        Self {
            serial,
            delay,
            config,
            gains: GainScales::default(),
            clock: TickClock::new(config.tick_s),
            stream: None,
            reply_stats: StreamStats::default(),
        }
    }

    /// Gives the line and the delay back.
    pub fn release(self) -> (S, D) {
        (self.serial, self.delay)
    }

    /// The gain scales in use.
    pub fn gains(&self) -> GainScales {
        self.gains
    }

    /// Counters of the continuous stream (zero if none ran).
    pub fn stream_stats(&self) -> StreamStats {
        self.stream
            .as_ref()
            .map(FrameReader::stats)
            .unwrap_or_default()
    }

    /// Counters of bytes skipped while waiting for polled replies.
    pub fn reply_stats(&self) -> StreamStats {
        self.reply_stats
    }

    /// The serial line, for a caller that needs to reopen it.
    pub fn serial_mut(&mut self) -> &mut S {
        &mut self.serial
    }
}

impl<S, D> Gx1<S, D>
where
    S: Read<u8> + Write<u8>,
    D: DelayNs,
{
    /// Reads the unit's gain scales from EEPROM; call once at start-up.
    ///
    /// A gain of 0 would scale every reading of that sensor to zero (a rover that
    /// never turns, in the heading filter's eyes), so it is refused and the gains
    /// in use stay as they were.
    pub fn read_gains(&mut self) -> Result<GainScales, Gx1Error<S::Error>> {
        let gains = GainScales {
            gyro: self.read_gain(EEPROM_GAIN_GYRO)?,
            accel: self.read_gain(EEPROM_GAIN_ACCEL)?,
            mag: self.read_gain(EEPROM_GAIN_MAG)?,
        };
        self.gains = gains;
        Ok(gains)
    }

    fn read_gain(&mut self, address: u16) -> Result<u16, Gx1Error<S::Error>> {
        match self.read_eeprom(address)? {
            0 => Err(Gx1Error::ZeroGain { address }),
            gain => Ok(gain),
        }
    }

    /// Firmware version (0xF0).
    pub fn firmware_version(&mut self) -> Result<FirmwareVersion, Gx1Error<S::Error>> {
        Ok(FirmwareVersion(
            self.request(&[cmd::FIRMWARE_VERSION])?.word(0),
        ))
    }

    /// Serial number (0xF1).
    pub fn serial_number(&mut self) -> Result<u16, Gx1Error<S::Error>> {
        Ok(self.request(&[cmd::SERIAL_NUMBER])?.word(0))
    }

    /// Raw A/D counts of every sensor (0x01).
    pub fn raw_sensors(&mut self) -> Result<(RawSensors, Stamp), Gx1Error<S::Error>> {
        let f = self.request(&[cmd::RAW_SENSORS])?;
        let w = |i| [f.word(i), f.word(i + 1), f.word(i + 2)];
        let raw = RawSensors {
            mag: w(0),
            accel: w(3),
            gyro: w(6),
        };
        Ok((raw, Stamp::of(&f, &mut self.clock)))
    }

    /// Gyro-stabilised (0x02) or instantaneous (0x03) vectors.
    pub fn vectors(&mut self, stabilised: bool) -> Result<(Vectors, Stamp), Gx1Error<S::Error>> {
        let command = if stabilised {
            cmd::GYRO_STAB_VECTORS
        } else {
            cmd::INST_VECTORS
        };
        let f = self.request(&[command])?;
        Ok((
            Vectors::from_words(&f, 0, &self.gains),
            Stamp::of(&f, &mut self.clock),
        ))
    }

    /// Instantaneous (0x04) or stabilised (0x05) quaternion.
    pub fn quaternion(
        &mut self,
        stabilised: bool,
    ) -> Result<(Quaternion, Stamp), Gx1Error<S::Error>> {
        let command = if stabilised {
            cmd::STAB_QUATERNION
        } else {
            cmd::INST_QUATERNION
        };
        let f = self.request(&[command])?;
        Ok((types::quaternion(&f, 0), Stamp::of(&f, &mut self.clock)))
    }

    /// Captures the gyro bias (0x06); the unit must stay still. Returns its two data bytes.
    pub fn capture_gyro_bias(&mut self) -> Result<u16, Gx1Error<S::Error>> {
        let timeout = self.config.bias_timeout_us;
        Ok(self
            .request_with(&[cmd::CAPTURE_GYRO_BIAS], timeout)?
            .word(0))
    }

    /// Temperature, °C (0x07).
    pub fn temperature(&mut self) -> Result<(f64, Stamp), Gx1Error<S::Error>> {
        let f = self.request(&[cmd::TEMPERATURE])?;
        Ok((temperature_c(f.word(0)), Stamp::of(&f, &mut self.clock)))
    }

    /// Instantaneous (0x0A) or stabilised (0x0B) orientation matrix.
    pub fn orientation_matrix(
        &mut self,
        stabilised: bool,
    ) -> Result<(Matrix3, Stamp), Gx1Error<S::Error>> {
        let command = if stabilised {
            cmd::STAB_MATRIX
        } else {
            cmd::INST_MATRIX
        };
        let f = self.request(&[command])?;
        Ok((types::matrix(&f), Stamp::of(&f, &mut self.clock)))
    }

    /// Stabilised quaternion with instantaneous field and acceleration and the
    /// rate (0x0C), or with instantaneous vectors (0x12).
    pub fn quaternion_vectors(
        &mut self,
        stabilised_vectors: bool,
    ) -> Result<QuaternionVectors, Gx1Error<S::Error>> {
        let command = if stabilised_vectors {
            cmd::STAB_QUATERNION_VECTORS
        } else {
            cmd::STAB_QUATERNION_INST_VECTORS
        };
        let f = self.request(&[command])?;
        Ok(QuaternionVectors {
            quaternion: types::quaternion(&f, 0),
            vectors: Vectors::from_words(&f, 4, &self.gains),
            stamp: Stamp::of(&f, &mut self.clock),
        })
    }

    /// Instantaneous (0x0D) or stabilised (0x0E) Euler angles.
    pub fn euler(&mut self, stabilised: bool) -> Result<(Euler, Stamp), Gx1Error<S::Error>> {
        let command = if stabilised {
            cmd::STAB_EULER
        } else {
            cmd::INST_EULER
        };
        let f = self.request(&[command])?;
        Ok((Euler::from_words(&f, 0), Stamp::of(&f, &mut self.clock)))
    }

    /// Stabilised Euler angles, acceleration and rate (0x31), the rover's stream.
    pub fn euler_accel_rate(&mut self) -> Result<EulerAccelRate, Gx1Error<S::Error>> {
        let f = self.request(&[cmd::EULER_ACCEL_RATE])?;
        Ok(EulerAccelRate::decode(&f, &self.gains, &mut self.clock))
    }

    /// Tares the unit's orientation to the current one (0x0F).
    pub fn tare(&mut self) -> Result<u16, Gx1Error<S::Error>> {
        let [a, b, c] = TARE_KEY;
        Ok(self.request(&[cmd::TARE, a, b, c])?.word(0))
    }

    /// Removes the tare (0x11).
    pub fn remove_tare(&mut self) -> Result<u16, Gx1Error<S::Error>> {
        let [a, b, c] = TARE_KEY;
        Ok(self.request(&[cmd::REMOVE_TARE, a, b, c])?.word(0))
    }

    /// Reads an EEPROM word (0x28).
    pub fn read_eeprom(&mut self, address: u16) -> Result<u16, Gx1Error<S::Error>> {
        let [hi, lo] = address.to_be_bytes();
        Ok(self.request(&[cmd::READ_EEPROM, hi, lo])?.word(0))
    }

    /// Writes an EEPROM word (0x29); returns the value the unit echoed.
    pub fn write_eeprom(&mut self, address: u16, value: u16) -> Result<u16, Gx1Error<S::Error>> {
        let [hi, lo] = address.to_be_bytes();
        let [dhi, dlo] = value.to_be_bytes();
        let (k1, k2) = EEPROM_WRITE_KEY;
        let f = self.request(&[cmd::WRITE_EEPROM, k1, hi, lo, dhi, dlo, k2])?;
        if f.word(0) != value {
            return Err(Gx1Error::UnexpectedReply {
                command: cmd::WRITE_EEPROM,
            });
        }
        Ok(f.word(0))
    }

    /// Switches the unit to 115200 baud (EEPROM word 44 = 21) and the bus with it,
    /// then checks the unit answers at the new rate. The reply to the write still
    /// comes at the old rate (devices.md §2, assumed).
    pub fn switch_to_115200(&mut self) -> Result<FirmwareVersion, Gx1Error<S::Error>>
    where
        S: BaudRate,
    {
        self.write_eeprom(EEPROM_BAUD, BAUD_CODE_115200)?;
        self.serial
            .set_baud(FAST_BAUD)
            .map_err(|error| Gx1Error::Baud {
                baud: FAST_BAUD,
                error,
            })?;
        self.firmware_version()
    }

    /// Starts continuous mode for `command` (usually 0x31) after a robust stop, and
    /// waits for the unit's ack.
    pub fn start_continuous(&mut self, command: u8) -> Result<(), Gx1Error<S::Error>> {
        let reader = FrameReader::new(command).ok_or(Gx1Error::UnknownCommand(command))?;
        self.stop_continuous()?;
        self.send(&[cmd::CONTINUOUS, 0, command])?;
        self.wait_continuous_ack(command)?;
        self.stream = Some(reader);
        Ok(())
    }

    /// Stops continuous mode robustly: stop, let the stream run out, flush input,
    /// stop again and wait for that ack (devices.md §2).
    pub fn stop_continuous(&mut self) -> Result<(), Gx1Error<S::Error>> {
        self.stream = None;
        self.send(&[cmd::CONTINUOUS, 0, 0])?;
        self.delay.delay_us(self.config.stop_settle_us);
        self.drain()?;
        self.send(&[cmd::CONTINUOUS, 0, 0])?;
        self.wait_continuous_ack(0)
    }

    /// The next good frame of the continuous stream, within the reply timeout
    /// and the byte cap of [`Gx1Config::max_frames_per_read`].
    pub fn next_frame(&mut self) -> Result<Frame, Gx1Error<S::Error>> {
        let mut deadline = Deadline::new(self.config.reply_timeout_us, self.config.stream_poll_us);
        let mut bytes = ByteBudget::new(&self.config);
        let reader = self.stream.as_mut().ok_or(Gx1Error::NotStreaming)?;
        let found = hunt_frame(
            &mut self.serial,
            &mut self.delay,
            reader,
            &mut deadline,
            &mut bytes,
        );
        if matches!(found, Err(HuntFailure::Bus(_))) {
            reader.reset();
        }
        found.map_err(|f| f.into_error(reader.command(), deadline.budget_us()))
    }

    /// The next 0x31 reading of a stream started with `start_continuous(0x31)`.
    pub fn next_euler_accel_rate(&mut self) -> Result<EulerAccelRate, Gx1Error<S::Error>> {
        let frame = self.next_frame()?;
        if frame.header() != cmd::EULER_ACCEL_RATE {
            return Err(Gx1Error::UnexpectedReply {
                command: frame.header(),
            });
        }
        Ok(EulerAccelRate::decode(&frame, &self.gains, &mut self.clock))
    }

    /// Sends a command and returns its checked reply.
    pub fn request(&mut self, bytes: &[u8]) -> Result<Frame, Gx1Error<S::Error>> {
        self.request_with(bytes, self.config.reply_timeout_us)
    }

    fn request_with(&mut self, bytes: &[u8], timeout_us: u32) -> Result<Frame, Gx1Error<S::Error>> {
        let Some(&command) = bytes.first() else {
            return Err(Gx1Error::UnknownCommand(0));
        };
        let mut reader = FrameReader::new(command).ok_or(Gx1Error::UnknownCommand(command))?;
        // Leftovers (a late reply, a stream tail) must not be taken for this reply.
        self.drain()?;
        self.send(bytes)?;
        let mut deadline = Deadline::new(timeout_us, self.config.poll_us);
        let mut bytes = ByteBudget::new(&self.config);
        self.hunt(&mut reader, &mut deadline, &mut bytes)
    }

    fn wait_continuous_ack(&mut self, command: u8) -> Result<(), Gx1Error<S::Error>> {
        let mut reader =
            FrameReader::new(cmd::CONTINUOUS).ok_or(Gx1Error::UnknownCommand(cmd::CONTINUOUS))?;
        // One deadline and one byte cap for the whole wait, however many
        // lookalikes go by.
        let mut deadline = Deadline::new(self.config.reply_timeout_us, self.config.poll_us);
        let mut bytes = ByteBudget::new(&self.config);
        loop {
            let ack = self.hunt(&mut reader, &mut deadline, &mut bytes)?;
            // `10 00 cmd ticks chk`: a stream frame may hold a lookalike; check the echo.
            if ack.as_bytes()[1] == 0 && ack.as_bytes()[2] == command {
                return Ok(());
            }
        }
    }

    fn hunt(
        &mut self,
        reader: &mut FrameReader,
        deadline: &mut Deadline,
        bytes: &mut ByteBudget,
    ) -> Result<Frame, Gx1Error<S::Error>> {
        let before = reader.stats();
        let result = hunt_frame(&mut self.serial, &mut self.delay, reader, deadline, bytes)
            .map_err(|f| f.into_error(reader.command(), deadline.budget_us()));
        let after = reader.stats();
        self.reply_stats.bad_checksums += after.bad_checksums - before.bad_checksums;
        self.reply_stats.lost_bytes += after.lost_bytes - before.lost_bytes;
        result
    }

    fn send(&mut self, bytes: &[u8]) -> Result<(), Gx1Error<S::Error>> {
        let mut deadline = Deadline::new(self.config.reply_timeout_us, self.config.poll_us);
        nb_io::write_all(&mut self.serial, &mut self.delay, &mut deadline, bytes).map_err(|f| {
            match f {
                ReadFailure::Bus(e) => Gx1Error::Serial(e),
                ReadFailure::Timeout => Gx1Error::WriteTimeout { command: bytes[0] },
            }
        })
    }

    fn drain(&mut self) -> Result<(), Gx1Error<S::Error>> {
        // 4 KiB is more than a second of stream at 115200; a unit still streaming
        // after that is caught by the ack check of the robust stop.
        let dropped = nb_io::drain_input(&mut self.serial, 4096).map_err(Gx1Error::Serial)?;
        self.reply_stats.lost_bytes += dropped as u64;
        Ok(())
    }
}

/// How many bytes one read may take in without finding its frame.
#[derive(Debug, Clone, Copy)]
struct ByteBudget {
    left: u32,
    cap: u32,
}

impl ByteBudget {
    fn new(config: &Gx1Config) -> Self {
        let cap = config
            .max_frames_per_read
            .max(1)
            .saturating_mul(frame::MAX_REPLY_LEN as u32);
        Self { left: cap, cap }
    }

    /// Takes one byte; `false` once the cap is used up.
    fn take(&mut self) -> bool {
        match self.left.checked_sub(1) {
            Some(left) => {
                self.left = left;
                true
            }
            None => false,
        }
    }
}

/// Why a hunt for a frame gave up.
enum HuntFailure<E> {
    /// The line stayed quiet for the whole deadline.
    Timeout,
    /// The byte cap was used up without a valid frame.
    TooManyBytes(u32),
    /// The bus failed.
    Bus(E),
}

impl<E> HuntFailure<E> {
    fn into_error(self, command: u8, timeout_us: u32) -> Gx1Error<E> {
        match self {
            HuntFailure::Timeout => Gx1Error::Timeout {
                command,
                timeout_ms: timeout_us / 1000,
            },
            HuntFailure::TooManyBytes(bytes) => Gx1Error::NoFrame { command, bytes },
            HuntFailure::Bus(e) => Gx1Error::Serial(e),
        }
    }
}

/// Feeds bytes to `reader` until it yields a frame, the deadline runs out while
/// the line is quiet, or `bytes` is used up while bytes keep coming.
fn hunt_frame<S, D>(
    serial: &mut S,
    delay: &mut D,
    reader: &mut FrameReader,
    deadline: &mut Deadline,
    bytes: &mut ByteBudget,
) -> Result<Frame, HuntFailure<S::Error>>
where
    S: Read<u8>,
    D: DelayNs,
{
    loop {
        if !bytes.take() {
            return Err(HuntFailure::TooManyBytes(bytes.cap));
        }
        match nb_io::read_byte(serial, delay, deadline) {
            Ok(byte) => {
                if let Some(frame) = reader.push(byte) {
                    return Ok(frame);
                }
            }
            Err(ReadFailure::Timeout) => return Err(HuntFailure::Timeout),
            Err(ReadFailure::Bus(e)) => return Err(HuntFailure::Bus(e)),
        }
    }
}

#[cfg(test)]
mod tests;

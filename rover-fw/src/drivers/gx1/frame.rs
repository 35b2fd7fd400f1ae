//! 3DM-GX1 reply frames: command bytes, reply lengths, the checksum, the
//! resynchronising stream reader and the unwrapping of the unit's timer ticks.

/// Command bytes of devices.md §2's table.
pub mod cmd {
    /// Raw sensor bits (A/D counts).
    pub const RAW_SENSORS: u8 = 0x01;
    /// Gyro-stabilised vectors.
    pub const GYRO_STAB_VECTORS: u8 = 0x02;
    /// Instantaneous vectors.
    pub const INST_VECTORS: u8 = 0x03;
    /// Instantaneous quaternion.
    pub const INST_QUATERNION: u8 = 0x04;
    /// Stabilised quaternion.
    pub const STAB_QUATERNION: u8 = 0x05;
    /// Capture gyro bias (unit still; takes seconds).
    pub const CAPTURE_GYRO_BIAS: u8 = 0x06;
    /// Temperature.
    pub const TEMPERATURE: u8 = 0x07;
    /// Instantaneous orientation matrix.
    pub const INST_MATRIX: u8 = 0x0A;
    /// Stabilised orientation matrix.
    pub const STAB_MATRIX: u8 = 0x0B;
    /// Stabilised quaternion plus vectors.
    pub const STAB_QUATERNION_VECTORS: u8 = 0x0C;
    /// Instantaneous Euler angles.
    pub const INST_EULER: u8 = 0x0D;
    /// Stabilised Euler angles.
    pub const STAB_EULER: u8 = 0x0E;
    /// Tare (followed by [`super::TARE_KEY`]).
    pub const TARE: u8 = 0x0F;
    /// Continuous mode (`10 00 cmd`; `10 00 00` stops).
    pub const CONTINUOUS: u8 = 0x10;
    /// Remove tare (followed by [`super::TARE_KEY`]).
    pub const REMOVE_TARE: u8 = 0x11;
    /// Stabilised quaternion plus instantaneous vectors.
    pub const STAB_QUATERNION_INST_VECTORS: u8 = 0x12;
    /// Read an EEPROM word (`28 addrHi addrLo`).
    pub const READ_EEPROM: u8 = 0x28;
    /// Write an EEPROM word (`29 71 addrHi addrLo dataHi dataLo AA`).
    pub const WRITE_EEPROM: u8 = 0x29;
    /// Stabilised Euler angles, instantaneous accelerations and rates.
    pub const EULER_ACCEL_RATE: u8 = 0x31;
    /// Firmware version number.
    pub const FIRMWARE_VERSION: u8 = 0xF0;
    /// Serial number.
    pub const SERIAL_NUMBER: u8 = 0xF1;
}

/// The three bytes that must follow tare and remove-tare.
pub const TARE_KEY: [u8; 3] = [0xC1, 0xC3, 0xC5];
/// First and last guard bytes of an EEPROM write.
pub const EEPROM_WRITE_KEY: (u8, u8) = (0x71, 0xAA);
/// Longest reply (0x0C and 0x12).
pub const MAX_REPLY_LEN: usize = 31;

/// Length of the reply to `command`, header and checksum included; `None` for a
/// byte that is not a command (the unit does not answer those).
pub const fn reply_len(command: u8) -> Option<usize> {
    match command {
        cmd::RAW_SENSORS | cmd::GYRO_STAB_VECTORS | cmd::INST_VECTORS => Some(23),
        cmd::INST_QUATERNION | cmd::STAB_QUATERNION => Some(13),
        cmd::CAPTURE_GYRO_BIAS | cmd::TARE | cmd::REMOVE_TARE => Some(5),
        cmd::TEMPERATURE | cmd::CONTINUOUS | cmd::READ_EEPROM | cmd::WRITE_EEPROM => Some(7),
        cmd::INST_MATRIX | cmd::STAB_MATRIX | cmd::EULER_ACCEL_RATE => Some(23),
        cmd::STAB_QUATERNION_VECTORS | cmd::STAB_QUATERNION_INST_VECTORS => Some(31),
        cmd::INST_EULER | cmd::STAB_EULER => Some(11),
        cmd::FIRMWARE_VERSION | cmd::SERIAL_NUMBER => Some(5),
        _ => None,
    }
}

/// The checksum of a reply: its header byte plus every big-endian word after it
/// but before the checksum, truncated to 16 bits (devices.md §2).
pub fn checksum(frame_without_checksum: &[u8]) -> u16 {
    let Some((&header, words)) = frame_without_checksum.split_first() else {
        return 0;
    };
    words
        .chunks(2)
        .map(|w| u16::from_be_bytes([w[0], *w.get(1).unwrap_or(&0)]))
        .fold(u16::from(header), u16::wrapping_add)
}

/// Whether a whole reply (checksum last) checks.
pub fn checksum_ok(frame: &[u8]) -> bool {
    if frame.len() < 3 {
        return false;
    }
    let (body, sum) = frame.split_at(frame.len() - 2);
    checksum(body) == u16::from_be_bytes([sum[0], sum[1]])
}

/// One reply whose checksum matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    bytes: [u8; MAX_REPLY_LEN],
    len: usize,
}

impl Frame {
    /// Checks and wraps a whole reply.
    pub fn new(bytes: &[u8]) -> Option<Self> {
        if bytes.len() > MAX_REPLY_LEN || !checksum_ok(bytes) {
            return None;
        }
        let mut frame = Self {
            bytes: [0; MAX_REPLY_LEN],
            len: bytes.len(),
        };
        frame.bytes[..bytes.len()].copy_from_slice(bytes);
        Some(frame)
    }

    /// The header, which is the command byte.
    pub fn header(&self) -> u8 {
        self.bytes[0]
    }

    /// The bytes of the frame, checksum included.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// The `i`-th big-endian word after the header.
    pub fn word(&self, i: usize) -> u16 {
        let at = 1 + 2 * i;
        u16::from_be_bytes([self.bytes[at], self.bytes[at + 1]])
    }

    /// The `i`-th word read as a signed value.
    pub fn int(&self, i: usize) -> i16 {
        self.word(i) as i16
    }

    /// The timer tick word just before the checksum.
    pub fn ticks(&self) -> u16 {
        // Frames shorter than header + ticks + checksum have no tick word.
        if self.len < 5 {
            return 0;
        }
        self.word((self.len - 5) / 2)
    }
}

/// Counters of a [`FrameReader`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Frames delivered.
    pub frames: u64,
    /// Candidate frames rejected for a bad checksum.
    pub bad_checksums: u64,
    /// Bytes that ended up in no delivered frame.
    pub lost_bytes: u64,
}

/// Finds frames of one command in a byte stream, resynchronising after noise:
/// hunt for the header, take the fixed length, keep it only if the checksum
/// matches, otherwise drop one byte and hunt again in what was already read
/// (devices.md §2). A dropped or corrupted byte so costs at most the frame it hit.
#[derive(Debug, Clone)]
pub struct FrameReader {
    header: u8,
    len: usize,
    buf: [u8; MAX_REPLY_LEN],
    fill: usize,
    stats: StreamStats,
}

impl FrameReader {
    /// A reader for the replies to `command`, or `None` if it has no reply.
    pub fn new(command: u8) -> Option<Self> {
        Some(Self {
            header: command,
            len: reply_len(command)?,
            buf: [0; MAX_REPLY_LEN],
            fill: 0,
            stats: StreamStats::default(),
        })
    }

    /// The command whose replies this reader looks for.
    pub fn command(&self) -> u8 {
        self.header
    }

    /// The counters so far.
    pub fn stats(&self) -> StreamStats {
        self.stats
    }

    /// Bytes waiting in a frame not yet complete.
    pub fn buffered(&self) -> usize {
        self.fill
    }

    /// Forgets a partial frame (counted as lost).
    pub fn reset(&mut self) {
        self.stats.lost_bytes += self.fill as u64;
        self.fill = 0;
    }

    /// Feeds one byte; returns a frame when this byte completed a good one.
    pub fn push(&mut self, byte: u8) -> Option<Frame> {
        if self.fill == 0 && byte != self.header {
            self.stats.lost_bytes += 1;
            return None;
        }
        self.buf[self.fill] = byte;
        self.fill += 1;
        if self.fill < self.len {
            return None;
        }
        if let Some(frame) = Frame::new(&self.buf[..self.len]) {
            self.stats.frames += 1;
            self.fill = 0;
            return Some(frame);
        }
        self.stats.bad_checksums += 1;
        self.resync();
        None
    }

    /// Drops the first byte of a rejected frame and restarts at the next header byte.
    fn resync(&mut self) {
        let next = self.buf[1..self.fill]
            .iter()
            .position(|&b| b == self.header);
        let drop = next.map_or(self.fill, |i| i + 1);
        self.stats.lost_bytes += drop as u64;
        self.buf.copy_within(drop..self.fill, 0);
        self.fill -= drop;
    }
}

/// Turns the unit's wrapping 16-bit timer ticks into a monotonic time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickClock {
    tick_s: f64,
    last: Option<u16>,
    total: u64,
}

/// Seconds per timer tick by default (devices.md §2: 6.5536 ms).
pub const DEFAULT_TICK_S: f64 = 0.006_553_6;

impl TickClock {
    /// A clock counting `tick_s` per tick.
    pub fn new(tick_s: f64) -> Self {
        Self {
            tick_s,
            last: None,
            total: 0,
        }
    }

    /// Takes the ticks of a new frame; returns the unit's time, s. The first frame
    /// sets the origin at its raw count; later ones add the wrapped difference, so
    /// frames must come at least once per wrap (65536 ticks, ~7 minutes).
    pub fn update(&mut self, ticks: u16) -> f64 {
        self.total = match self.last {
            None => u64::from(ticks),
            Some(last) => self.total + u64::from(ticks.wrapping_sub(last)),
        };
        self.last = Some(ticks);
        self.seconds()
    }

    /// The unit's time at the latest frame, s.
    pub fn seconds(&self) -> f64 {
        self.total as f64 * self.tick_s
    }

    /// Total unwrapped ticks at the latest frame.
    pub fn total_ticks(&self) -> u64 {
        self.total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drivers::vectors;

    #[test]
    fn the_checksum_example_of_the_spec_checks() {
        let v = vectors::load("gx1.json");
        let example = v
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c.get("checksum_example").is_some())
            .expect("gx1.json has the checksum example");
        let frame = vectors::hex(example["reply"].as_str().unwrap());
        assert_eq!(checksum(&frame[..frame.len() - 2]), 0x1242);
        assert!(checksum_ok(&frame));
    }

    #[test]
    fn every_vector_reply_has_the_length_of_its_command_and_a_good_checksum() {
        for case in vectors::load("gx1.json").as_array().unwrap() {
            let reply = vectors::hex(case["reply"].as_str().unwrap());
            assert!(checksum_ok(&reply), "{case}");
            if let Some(command) = case.get("command") {
                let byte = command[0].as_u64().unwrap() as u8;
                assert_eq!(reply_len(byte), Some(reply.len()), "{case}");
                assert_eq!(reply[0], byte);
            }
        }
    }

    fn euler_frames(n: u16) -> Vec<u8> {
        let mut out = Vec::new();
        for i in 0..n {
            let mut f = vec![cmd::EULER_ACCEL_RATE];
            for w in 0..10u16 {
                f.extend_from_slice(&(i.wrapping_mul(31).wrapping_add(w * 0x1031)).to_be_bytes());
            }
            let sum = checksum(&f);
            f.extend_from_slice(&sum.to_be_bytes());
            out.extend(f);
        }
        out
    }

    #[test]
    fn a_clean_stream_delivers_every_frame_and_loses_nothing() {
        let mut reader = FrameReader::new(cmd::EULER_ACCEL_RATE).unwrap();
        let frames = euler_frames(50)
            .into_iter()
            .filter_map(|b| reader.push(b))
            .count();
        assert_eq!(frames, 50);
        assert_eq!(
            reader.stats(),
            StreamStats {
                frames: 50,
                bad_checksums: 0,
                lost_bytes: 0
            }
        );
    }

    #[test]
    fn a_dropped_byte_costs_at_most_the_frame_it_was_in() {
        for at in [0usize, 1, 11, 22, 23 * 7 + 5] {
            let mut bytes = euler_frames(20);
            bytes.remove(at);
            let mut reader = FrameReader::new(cmd::EULER_ACCEL_RATE).unwrap();
            let frames = bytes.into_iter().filter_map(|b| reader.push(b)).count();
            assert!(frames >= 19, "byte {at} dropped: {frames} frames");
            assert_eq!(reader.stats().lost_bytes, 22, "byte {at} dropped");
        }
    }

    #[test]
    fn noise_between_frames_is_skipped_and_counted() {
        let mut bytes = vec![0x31, 0x00, 0x31, 0x55];
        bytes.extend(euler_frames(3));
        let mut reader = FrameReader::new(cmd::EULER_ACCEL_RATE).unwrap();
        let frames = bytes.into_iter().filter_map(|b| reader.push(b)).count();
        assert_eq!(frames, 3);
        assert_eq!(reader.stats().lost_bytes, 4);
        assert!(reader.stats().bad_checksums >= 1);
    }

    #[test]
    fn ticks_unwrap_into_a_monotonic_time_across_the_16_bit_wrap() {
        let mut clock = TickClock::new(DEFAULT_TICK_S);
        let mut previous = clock.update(65_530);
        for ticks in [65_534u16, 3, 10, 40_000, 65_535, 2] {
            let now = clock.update(ticks);
            assert!(now > previous, "{now} after {previous}");
            previous = now;
        }
        assert_eq!(clock.total_ticks(), 2 * 65_536 + 2);
    }
}

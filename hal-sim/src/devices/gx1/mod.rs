//! Microstrain 3DM-GX1 command state machine (devices.md §2).
//!
//! [`Gx1::feed`] takes each received byte with the instant it arrived; when a command
//! is complete it returns the reply, stamped with the time it may start on the wire.
//! [`Gx1::poll`] produces continuous-mode frames and delayed replies (gyro bias
//! capture). Sensor values come from a closure so the IMU model is only sampled when
//! a reply needs it. Replies carry the baud rate to use after them (EEPROM word 44).

pub(crate) mod frame;

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Serialize;

use crate::world::config::Gx1Config;
use crate::world::imu::ImuReading;
use frame::{euler_word, frame, temperature_word, ticks_word, unit_word, vector_word};

/// Default line rate.
pub const GX1_BAUD_DEFAULT: u32 = 38400;
/// Line rate after EEPROM word 44 is set to [`BAUD_CODE_115200`].
pub const GX1_BAUD_FAST: u32 = 115_200;
/// EEPROM word holding the baud-rate code.
pub const EEPROM_BAUD: u16 = 44;
/// Word-44 value selecting 115200 baud; any other value selects 38400 (assumed).
pub const BAUD_CODE_115200: u16 = 21;
/// EEPROM words of the gain scales (gyro, accel, mag).
pub const EEPROM_GAIN_GYRO: u16 = 130;
/// Accelerometer gain scale word.
pub const EEPROM_GAIN_ACCEL: u16 = 230;
/// Magnetometer gain scale word.
pub const EEPROM_GAIN_MAG: u16 = 232;
/// Second byte of an EEPROM write (`29 71 ...`).
const WRITE_MAGIC_1: u8 = 0x71;
/// Last byte of an EEPROM write.
const WRITE_MAGIC_2: u8 = 0xAA;
/// Bytes after 0x0F (tare) and 0x11 (remove tare).
const TARE_MAGIC: [u8; 3] = [0xC1, 0xC3, 0xC5];

/// A reply and when it may start on the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gx1Reply {
    /// The reply bytes.
    pub bytes: Vec<u8>,
    /// Earliest start on the wire, since power-up.
    pub at: Duration,
    /// The line rate to use from the byte after this reply.
    pub baud_after: Option<u32>,
    /// This reply completes a gyro bias capture: the IMU bias is now removed.
    pub bias_captured: bool,
}

/// Counters of what the unit did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Gx1Stats {
    /// Replies and continuous frames produced.
    pub frames_sent: u64,
    /// Of those, continuous-mode frames.
    pub continuous_frames: u64,
    /// Bytes received.
    pub bytes_received: u64,
    /// Command bytes the unit does not know (no reply).
    pub unknown_commands: u64,
    /// Incomplete multi-byte commands discarded after the timeout.
    pub partial_discarded: u64,
    /// Commands with wrong confirmation bytes (no reply).
    pub bad_magic: u64,
    /// Bytes ignored during a gyro bias capture.
    pub ignored_while_busy: u64,
    /// Bytes corrupted by fault injection, both directions.
    pub bytes_corrupted: u64,
    /// Bytes dropped by fault injection, both directions.
    pub bytes_dropped: u64,
    /// Bytes garbled because the host set another line rate on its port.
    pub baud_mismatch_bytes: u64,
}

/// Total length of the command starting with `cmd`, or `None` for an unknown one.
fn command_len(cmd: u8) -> Option<usize> {
    match cmd {
        0x01..=0x07 | 0x0A..=0x0E | 0x12 | 0x31 | 0xF0 | 0xF1 => Some(1),
        0x10 | 0x28 => Some(3),
        0x0F | 0x11 => Some(4),
        0x29 => Some(7),
        _ => None,
    }
}

/// Commands whose reply can be streamed in continuous mode.
fn streamable(cmd: u8) -> bool {
    matches!(cmd, 0x01..=0x05 | 0x07 | 0x0A..=0x0E | 0x12 | 0x31)
}

/// The emulated unit.
#[derive(Debug, Clone)]
pub struct Gx1 {
    cfg: Gx1Config,
    eeprom: BTreeMap<u16, u16>,
    baud: u32,
    partial: Vec<u8>,
    last_byte_at: Duration,
    continuous: Option<u8>,
    next_frame_at: Duration,
    tare_yaw_deg: f64,
    busy_until: Option<Duration>,
    stats: Gx1Stats,
}

impl Gx1 {
    /// A unit at power-up: 38400 baud, gains 10000 / 8500 / 2000, no tare, polled mode.
    pub fn new(cfg: Gx1Config) -> Self {
        let eeprom = BTreeMap::from([
            (EEPROM_BAUD, 0),
            (EEPROM_GAIN_GYRO, 10000),
            (EEPROM_GAIN_ACCEL, 8500),
            (EEPROM_GAIN_MAG, 2000),
        ]);
        Self {
            cfg,
            eeprom,
            baud: GX1_BAUD_DEFAULT,
            partial: Vec::with_capacity(8),
            last_byte_at: Duration::ZERO,
            continuous: None,
            next_frame_at: Duration::ZERO,
            tare_yaw_deg: 0.0,
            busy_until: None,
            stats: Gx1Stats::default(),
        }
    }

    /// The line rate in use now.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// The streamed command, if continuous mode is on.
    pub fn continuous(&self) -> Option<u8> {
        self.continuous
    }

    /// What the unit has counted.
    pub fn stats(&self) -> Gx1Stats {
        self.stats
    }

    pub(crate) fn stats_mut(&mut self) -> &mut Gx1Stats {
        &mut self.stats
    }

    /// An EEPROM word (0 if never written).
    pub fn eeprom(&self, addr: u16) -> u16 {
        self.eeprom.get(&addr).copied().unwrap_or(0)
    }

    /// Takes one byte whose stop bit arrived at `at`; returns the reply of a command
    /// it completes. `imu` is sampled only when a reply needs sensor values.
    pub fn feed(
        &mut self,
        byte: u8,
        at: Duration,
        imu: &mut impl FnMut() -> ImuReading,
    ) -> Option<Gx1Reply> {
        self.stats.bytes_received += 1;
        if self.busy_until.is_some() {
            self.stats.ignored_while_busy += 1;
            return None;
        }
        let timeout = Duration::from_secs_f64(self.cfg.partial_command_timeout_s);
        if !self.partial.is_empty() && at.saturating_sub(self.last_byte_at) > timeout {
            self.partial.clear();
            self.stats.partial_discarded += 1;
        }
        self.last_byte_at = at;
        self.partial.push(byte);
        let Some(len) = command_len(self.partial[0]) else {
            self.partial.clear();
            self.stats.unknown_commands += 1;
            return None;
        };
        if self.partial.len() < len {
            return None;
        }
        let cmd = std::mem::take(&mut self.partial);
        let reply = self.execute(&cmd, at, imu);
        self.partial = cmd;
        self.partial.clear();
        if reply.is_some() {
            self.stats.frames_sent += 1;
        }
        reply
    }

    /// Produces what is due at `now` without input: the end of a gyro bias capture,
    /// or the next continuous-mode frame.
    pub fn poll(
        &mut self,
        now: Duration,
        imu: &mut impl FnMut() -> ImuReading,
    ) -> Option<Gx1Reply> {
        if let Some(until) = self.busy_until {
            if now < until {
                return None;
            }
            self.busy_until = None;
            self.stats.frames_sent += 1;
            let mut r = self.reply(0x06, &[], until);
            r.bias_captured = true;
            return Some(r);
        }
        let cmd = self.continuous?;
        if now < self.next_frame_at {
            return None;
        }
        let reading = imu();
        let bytes = self.data_frame(cmd, &reading, now);
        let period = self.frame_period(bytes.len());
        // Keep the grid; if the caller fell behind by more than a frame, restart it.
        self.next_frame_at = if now - self.next_frame_at > period {
            now + period
        } else {
            self.next_frame_at + period
        };
        self.stats.frames_sent += 1;
        self.stats.continuous_frames += 1;
        Some(Gx1Reply {
            bytes,
            at: now,
            baud_after: None,
            bias_captured: false,
        })
    }

    /// When [`Gx1::poll`] next has something to produce.
    pub fn next_deadline(&self) -> Option<Duration> {
        self.busy_until
            .or(self.continuous.map(|_| self.next_frame_at))
    }

    /// Continuous-mode period: the configured rate, but never faster than the line
    /// can carry the frame.
    fn frame_period(&self, len: usize) -> Duration {
        let wire = Duration::from_nanos(10 * 1_000_000_000 * len as u64 / u64::from(self.baud));
        Duration::from_secs_f64(1.0 / self.cfg.continuous_rate_hz).max(wire)
    }

    fn reply(&self, header: u8, words: &[u16], at: Duration) -> Gx1Reply {
        let mut w = words.to_vec();
        w.push(ticks_word(at.as_secs_f64()));
        Gx1Reply {
            bytes: frame(header, &w),
            at,
            baud_after: None,
            bias_captured: false,
        }
    }

    fn execute(
        &mut self,
        cmd: &[u8],
        at: Duration,
        imu: &mut impl FnMut() -> ImuReading,
    ) -> Option<Gx1Reply> {
        let c = cmd[0];
        match c {
            0xF0 => Some(Gx1Reply {
                bytes: frame(c, &[self.cfg.firmware]),
                at,
                baud_after: None,
                bias_captured: false,
            }),
            0xF1 => Some(Gx1Reply {
                bytes: frame(c, &[self.cfg.serial_number]),
                at,
                baud_after: None,
                bias_captured: false,
            }),
            0x06 => {
                // The unit must be still; it answers when the capture is over.
                self.busy_until = Some(at + Duration::from_secs_f64(self.cfg.bias_capture_s));
                None
            }
            0x0F | 0x11 => {
                if cmd[1..] != TARE_MAGIC {
                    self.stats.bad_magic += 1;
                    return None;
                }
                self.tare_yaw_deg = if c == 0x0F {
                    imu().stab_euler_deg[2]
                } else {
                    0.0
                };
                Some(self.reply(c, &[], at))
            }
            0x10 => {
                let target = cmd[2];
                if cmd[1] != 0 || (target != 0 && !streamable(target)) {
                    self.stats.bad_magic += 1;
                    return None;
                }
                self.continuous = (target != 0).then_some(target);
                let ack = self.reply(c, &[u16::from(target)], at);
                // The first frame follows the acknowledgement on the wire.
                self.next_frame_at = at + self.frame_period(ack.bytes.len());
                Some(ack)
            }
            0x28 => {
                let addr = u16::from_be_bytes([cmd[1], cmd[2]]);
                Some(self.reply(c, &[self.eeprom(addr)], at))
            }
            0x29 => {
                if cmd[1] != WRITE_MAGIC_1 || cmd[6] != WRITE_MAGIC_2 {
                    self.stats.bad_magic += 1;
                    return None;
                }
                let addr = u16::from_be_bytes([cmd[2], cmd[3]]);
                let value = u16::from_be_bytes([cmd[4], cmd[5]]);
                self.eeprom.insert(addr, value);
                let mut r = self.reply(c, &[value], at);
                if addr == EEPROM_BAUD {
                    let baud = if value == BAUD_CODE_115200 {
                        GX1_BAUD_FAST
                    } else {
                        GX1_BAUD_DEFAULT
                    };
                    self.baud = baud;
                    r.baud_after = Some(baud);
                }
                Some(r)
            }
            _ => {
                let reading = imu();
                Some(Gx1Reply {
                    bytes: self.data_frame(c, &reading, at),
                    at,
                    baud_after: None,
                    bias_captured: false,
                })
            }
        }
    }

    /// The reply of a data command (everything that reports sensor values).
    fn data_frame(&self, c: u8, r: &ImuReading, at: Duration) -> Vec<u8> {
        let gyro = self.eeprom(EEPROM_GAIN_GYRO);
        let accel = self.eeprom(EEPROM_GAIN_ACCEL);
        let mag = self.eeprom(EEPROM_GAIN_MAG);
        let vec3 = |v: &[f64; 3], gain: u16| v.map(|x| vector_word(x, gain));
        let tared = |e: &[f64; 3]| [e[0], e[1], wrap_deg(e[2] - self.tare_yaw_deg)];
        let stab = tared(&r.stab_euler_deg);
        let inst = tared(&r.inst_euler_deg);
        let mut w: Vec<u16> = Vec::with_capacity(14);
        match c {
            0x01 => {
                // (assumed) raw A/D bits: the scaled vector as 16-bit offset binary.
                for v in [
                    vec3(&r.mag_gauss, mag),
                    vec3(&r.accel_g, accel),
                    vec3(&r.rate_rad_s, gyro),
                ] {
                    w.extend(v.map(|x| x ^ 0x8000));
                }
            }
            0x02 => {
                w.extend(vec3(&r.stab_mag_gauss, mag));
                w.extend(vec3(&r.stab_accel_g, accel));
                w.extend(vec3(&r.rate_rad_s, gyro));
            }
            0x03 => {
                w.extend(vec3(&r.mag_gauss, mag));
                w.extend(vec3(&r.accel_g, accel));
                w.extend(vec3(&r.rate_rad_s, gyro));
            }
            0x04 => w.extend(quaternion(&inst).map(unit_word)),
            0x05 => w.extend(quaternion(&stab).map(unit_word)),
            0x07 => w.push(temperature_word(r.temperature_c)),
            0x0A => w.extend(matrix_columns(&inst).map(unit_word)),
            0x0B => w.extend(matrix_columns(&stab).map(unit_word)),
            0x0C | 0x12 => {
                w.extend(quaternion(&stab).map(unit_word));
                w.extend(vec3(&r.mag_gauss, mag));
                w.extend(vec3(&r.accel_g, accel));
                w.extend(vec3(&r.rate_rad_s, gyro));
            }
            0x0D => w.extend(inst.map(euler_word)),
            0x0E => w.extend(stab.map(euler_word)),
            _ => {
                // 0x31: stabilised Euler, instantaneous accel, rate.
                w.extend(stab.map(euler_word));
                w.extend(vec3(&r.accel_g, accel));
                w.extend(vec3(&r.rate_rad_s, gyro));
            }
        }
        w.push(ticks_word(at.as_secs_f64()));
        frame(c, &w)
    }
}

/// Wraps degrees to [-180, 180).
fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

/// Quaternion (q0 scalar first) of roll, pitch, yaw in degrees (Z-Y-X order).
fn quaternion(e: &[f64; 3]) -> [f64; 4] {
    let [r, p, y] = e.map(|d| d.to_radians() / 2.0);
    let (sr, cr, sp, cp, sy, cy) = (r.sin(), r.cos(), p.sin(), p.cos(), y.sin(), y.cos());
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Orientation matrix (body to earth, Z-Y-X) of roll, pitch, yaw in degrees, listed
/// column by column (assumed order, devices.md §2).
fn matrix_columns(e: &[f64; 3]) -> [f64; 9] {
    let [r, p, y] = e.map(f64::to_radians);
    let (sr, cr, sp, cp, sy, cy) = (r.sin(), r.cos(), p.sin(), p.cos(), y.sin(), y.cos());
    let m = [
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ];
    [
        m[0][0], m[1][0], m[2][0], m[0][1], m[1][1], m[2][1], m[0][2], m[1][2], m[2][2],
    ]
}

#[cfg(test)]
mod tests;

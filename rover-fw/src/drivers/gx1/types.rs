//! 3DM-GX1 readings in SI units, decoded from checked frames (devices.md §2 scales).

use super::frame::{Frame, TickClock};

/// Standard gravity, m/s² per g: the unit reports accelerations in g.
pub const STANDARD_GRAVITY: f64 = 9.806_65;
/// Euler angle counts per full turn (int16 * 360/65536 degrees).
const EULER_COUNTS_PER_TURN: f64 = 65_536.0;
/// Quaternion and matrix elements are int16 / 8192.
const UNIT_SCALE: f64 = 8_192.0;
/// Vectors are int16 * GainScale / 32768000.
const VECTOR_DIVISOR: f64 = 32_768_000.0;

/// Per-unit gain scales, read from EEPROM words 130 (gyro), 230 (accel), 232 (mag).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GainScales {
    /// Gyro gain scale.
    pub gyro: u16,
    /// Accelerometer gain scale.
    pub accel: u16,
    /// Magnetometer gain scale.
    pub mag: u16,
}

impl Default for GainScales {
    /// The values the emulator serves; real units differ, so read them at start-up.
    fn default() -> Self {
        Self {
            gyro: 10_000,
            accel: 8_500,
            mag: 2_000,
        }
    }
}

impl GainScales {
    /// Angular rate for a raw vector word, rad/s.
    pub fn rate_rad_s(&self, raw: i16) -> f64 {
        f64::from(raw) * f64::from(self.gyro) / VECTOR_DIVISOR
    }

    /// Acceleration for a raw vector word, m/s².
    pub fn accel_mps2(&self, raw: i16) -> f64 {
        f64::from(raw) * f64::from(self.accel) / VECTOR_DIVISOR * STANDARD_GRAVITY
    }

    /// Magnetic field for a raw vector word, gauss.
    pub fn mag_gauss(&self, raw: i16) -> f64 {
        f64::from(raw) * f64::from(self.mag) / VECTOR_DIVISOR
    }

    /// Smallest rate step, rad/s.
    pub fn rate_resolution(&self) -> f64 {
        self.rate_rad_s(1)
    }

    /// Smallest acceleration step, m/s².
    pub fn accel_resolution(&self) -> f64 {
        self.accel_mps2(1)
    }
}

/// When the unit sampled a reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamp {
    /// The raw 16-bit timer word.
    pub ticks: u16,
    /// The unit's unwrapped time, s.
    pub time_s: f64,
}

impl Stamp {
    pub(crate) fn of(frame: &Frame, clock: &mut TickClock) -> Self {
        let ticks = frame.ticks();
        Self {
            ticks,
            time_s: clock.update(ticks),
        }
    }
}

/// Roll, pitch and yaw, radians (yaw -π..π).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Euler {
    /// Roll, rad.
    pub roll: f64,
    /// Pitch, rad.
    pub pitch: f64,
    /// Yaw, rad.
    pub yaw: f64,
}

impl Euler {
    pub(crate) fn from_words(frame: &Frame, first: usize) -> Self {
        let angle =
            |i| f64::from(frame.int(first + i)) * core::f64::consts::TAU / EULER_COUNTS_PER_TURN;
        Self {
            roll: angle(0),
            pitch: angle(1),
            yaw: angle(2),
        }
    }

    /// One count of the Euler scale, rad.
    pub fn resolution() -> f64 {
        core::f64::consts::TAU / EULER_COUNTS_PER_TURN
    }
}

/// A 3-vector in the unit's frame.
pub type Vec3 = [f64; 3];

/// Magnetic field, acceleration and angular rate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vectors {
    /// Magnetic field, gauss.
    pub mag_gauss: Vec3,
    /// Acceleration, m/s².
    pub accel_mps2: Vec3,
    /// Angular rate, rad/s.
    pub rate_rad_s: Vec3,
}

impl Vectors {
    pub(crate) fn from_words(frame: &Frame, first: usize, gains: &GainScales) -> Self {
        let v = |base: usize, f: &dyn Fn(i16) -> f64| {
            [
                f(frame.int(first + base)),
                f(frame.int(first + base + 1)),
                f(frame.int(first + base + 2)),
            ]
        };
        Self {
            mag_gauss: v(0, &|r| gains.mag_gauss(r)),
            accel_mps2: v(3, &|r| gains.accel_mps2(r)),
            rate_rad_s: v(6, &|r| gains.rate_rad_s(r)),
        }
    }
}

/// A unit quaternion q0 (scalar) .. q3.
pub type Quaternion = [f64; 4];

pub(crate) fn quaternion(frame: &Frame, first: usize) -> Quaternion {
    core::array::from_fn(|i| f64::from(frame.int(first + i)) / UNIT_SCALE)
}

/// Orientation matrix, row-major `m[row][col]`; the unit sends it column by column
/// (devices.md §2, assumed).
pub type Matrix3 = [[f64; 3]; 3];

pub(crate) fn matrix(frame: &Frame) -> Matrix3 {
    let mut m = [[0.0; 3]; 3];
    for col in 0..3 {
        for (row, cell) in m.iter_mut().enumerate() {
            cell[col] = f64::from(frame.int(col * 3 + row)) / UNIT_SCALE;
        }
    }
    m
}

/// Raw A/D counts of every sensor (0 = 0 V, 65535 = 5 V).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawSensors {
    /// Magnetometer x, y, z.
    pub mag: [u16; 3],
    /// Accelerometer x, y, z.
    pub accel: [u16; 3],
    /// Gyro x, y, z.
    pub gyro: [u16; 3],
}

/// Stabilised Euler angles with instantaneous acceleration and rate (0x31).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerAccelRate {
    /// Stabilised orientation.
    pub euler: Euler,
    /// Acceleration, m/s².
    pub accel_mps2: Vec3,
    /// Angular rate, rad/s.
    pub rate_rad_s: Vec3,
    /// When the unit sampled it.
    pub stamp: Stamp,
}

impl EulerAccelRate {
    /// Decodes a checked 0x31 frame.
    pub fn decode(frame: &Frame, gains: &GainScales, clock: &mut TickClock) -> Self {
        let v = |first: usize, f: &dyn Fn(i16) -> f64| {
            [
                f(frame.int(first)),
                f(frame.int(first + 1)),
                f(frame.int(first + 2)),
            ]
        };
        Self {
            euler: Euler::from_words(frame, 0),
            accel_mps2: v(3, &|r| gains.accel_mps2(r)),
            rate_rad_s: v(6, &|r| gains.rate_rad_s(r)),
            stamp: Stamp::of(frame, clock),
        }
    }
}

/// Quaternion with the field, acceleration and rate vectors (0x0C, 0x12).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuaternionVectors {
    /// Stabilised orientation.
    pub quaternion: Quaternion,
    /// Field, acceleration and rate.
    pub vectors: Vectors,
    /// When the unit sampled it.
    pub stamp: Stamp,
}

/// Firmware version number, `3103` for 3.1.03.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FirmwareVersion(pub u16);

impl core::fmt::Display for FirmwareVersion {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let n = self.0;
        write!(f, "{}.{}.{:02}", n / 1000, (n / 100) % 10, n % 100)
    }
}

/// Temperature from its raw word, °C: ((raw * 5 / 65536) - 0.5) * 100 (devices.md §2).
pub fn temperature_c(raw: u16) -> f64 {
    (f64::from(raw) * 5.0 / 65_536.0 - 0.5) * 100.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn firmware_3103_reads_as_three_one_oh_three() {
        assert_eq!(FirmwareVersion(3103).to_string(), "3.1.03");
    }

    #[test]
    fn room_temperature_comes_out_in_degrees_celsius() {
        // 0.75 V is 25 °C on the scale of devices.md §2.
        assert!((temperature_c(9_830) - 25.0).abs() < 0.01);
    }
}

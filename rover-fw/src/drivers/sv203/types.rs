//! Domain types of the SV203 servo boards: addresses, positions, steering angles
//! and drive speed levels, with the calibration that maps between them.

use core::fmt;

/// A board id as set by its jumpers; id 0 addresses every board at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct BoardId(pub u8);

impl BoardId {
    /// `BD0`: every board on the line listens (writes only; boards cannot answer together).
    pub const ALL: BoardId = BoardId(0);

    /// Whether this id names every board.
    pub fn is_broadcast(self) -> bool {
        self.0 == 0
    }
}

impl fmt::Display for BoardId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A servo output of one board, 1..=8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ServoId(u8);

impl ServoId {
    /// Lowest servo number on a board.
    pub const MIN: u8 = 1;
    /// Highest servo number on a board.
    pub const MAX: u8 = 8;

    /// The servo `n`, or `None` outside 1..=8.
    pub const fn new(n: u8) -> Option<Self> {
        if n >= Self::MIN && n <= Self::MAX {
            Some(Self(n))
        } else {
            None
        }
    }

    /// The servo number as the board spells it.
    pub const fn get(self) -> u8 {
        self.0
    }
}

/// One servo on the shared line: which board, which output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ServoAddress {
    /// The board the servo is wired to.
    pub board: BoardId,
    /// The output on that board.
    pub servo: ServoId,
}

impl fmt::Display for ServoAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "board {} servo {}", self.board, self.servo.0)
    }
}

/// A servo position count, 0..=255 (`M` command). 0 stops the pulses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ServoPosition(pub u8);

impl ServoPosition {
    /// `M0`: no pulses, the servo goes limp.
    pub const OFF: ServoPosition = ServoPosition(0);
    /// Centre of travel (1.5 ms pulse), where every servo starts (devices.md §1).
    pub const NEUTRAL: ServoPosition = ServoPosition(128);
}

/// A steering angle, radians, positive to the left (counter-clockwise from above).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct SteeringAngle(pub f64);

/// A drive speed level, -10..=10; negative drives backwards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct SpeedLevel(i8);

impl SpeedLevel {
    /// The continuous-rotation servos have ten levels each way (thesis §5.2.1).
    pub const MAX: i8 = 10;
    /// Stopped.
    pub const STOP: SpeedLevel = SpeedLevel(0);

    /// The level `n`, or `None` outside -10..=10.
    pub const fn new(n: i8) -> Option<Self> {
        if n >= -Self::MAX && n <= Self::MAX {
            Some(Self(n))
        } else {
            None
        }
    }

    /// The level `n` clamped to -10..=10.
    pub const fn clamped(n: i8) -> Self {
        if n > Self::MAX {
            Self(Self::MAX)
        } else if n < -Self::MAX {
            Self(-Self::MAX)
        } else {
            Self(n)
        }
    }

    /// The signed level.
    pub const fn get(self) -> i8 {
        self.0
    }

    /// The level without its sign.
    pub const fn magnitude(self) -> u8 {
        self.0.unsigned_abs()
    }
}

/// How steering positions map to angles (devices.md §1, all assumed defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringCalibration {
    /// Position of the straight-ahead pulse, counts (128).
    pub neutral: f64,
    /// Counts per degree of steering (127 counts ~ 90 degrees: 1.411).
    pub counts_per_degree: f64,
}

impl Default for SteeringCalibration {
    fn default() -> Self {
        Self {
            neutral: 128.0,
            counts_per_degree: 1.411,
        }
    }
}

impl SteeringCalibration {
    /// The position for `angle`, clamped to the pulse range 1..=255; `None` when
    /// the angle (or the calibration) is NaN or infinite.
    ///
    /// A NaN would otherwise cast to position 0, `M0`, which switches the servo's
    /// pulses off and lets the wheel flop: no angle is better than that one.
    pub fn try_position(&self, angle: SteeringAngle) -> Option<ServoPosition> {
        let counts = self.neutral + angle.0.to_degrees() * self.counts_per_degree;
        if !counts.is_finite() {
            return None;
        }
        // Clamp, then round: the cast of a value inside 1..=255 is exact.
        Some(ServoPosition(counts.round().clamp(1.0, 255.0) as u8))
    }

    /// The position for `angle`, clamped to the pulse range 1..=255. A NaN or
    /// infinite angle gives the neutral (straight-ahead) position, never `M0`;
    /// the drivers' `set_steering` refuse such an angle with an error instead.
    pub fn position(&self, angle: SteeringAngle) -> ServoPosition {
        self.try_position(angle).unwrap_or_else(|| {
            self.try_position(SteeringAngle(0.0))
                .unwrap_or(ServoPosition::NEUTRAL)
        })
    }

    /// The angle a position steers to.
    pub fn angle(&self, position: ServoPosition) -> SteeringAngle {
        let degrees = (f64::from(position.0) - self.neutral) / self.counts_per_degree;
        SteeringAngle(degrees.to_radians())
    }
}

/// How drive positions map to speed levels (devices.md §1, all assumed defaults):
/// `|p - neutral| <= dead_band` is stop, above it each `counts_per_level` counts is
/// one more level, up to ten.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveCalibration {
    /// Position that stops the wheel, counts (128).
    pub neutral: u8,
    /// Half-width of the stop band, counts (10).
    pub dead_band: u8,
    /// Counts per speed level beyond the stop band (4).
    pub counts_per_level: u8,
    /// Rim speed gained per level, m/s (0.02).
    pub level_speed_mps: f64,
}

impl Default for DriveCalibration {
    fn default() -> Self {
        Self {
            neutral: 128,
            dead_band: 10,
            counts_per_level: 4,
            level_speed_mps: 0.02,
        }
    }
}

impl DriveCalibration {
    /// The position for `level`: the middle of that level's band, so a small trim
    /// error on the board still lands in the right level.
    pub fn position(&self, level: SpeedLevel) -> ServoPosition {
        let magnitude = i32::from(level.magnitude());
        if magnitude == 0 {
            return ServoPosition(self.neutral);
        }
        let per = i32::from(self.counts_per_level);
        let offset = i32::from(self.dead_band) + per * (magnitude - 1) + (per + 1) / 2;
        let signed = if level.get() > 0 { offset } else { -offset };
        ServoPosition((i32::from(self.neutral) + signed).clamp(1, 255) as u8)
    }

    /// The level a position drives at (the inverse mapping of devices.md §1).
    pub fn level(&self, position: ServoPosition) -> SpeedLevel {
        let delta = i32::from(position.0) - i32::from(self.neutral);
        let excess = delta.abs() - i32::from(self.dead_band);
        if excess <= 0 || position == ServoPosition::OFF {
            return SpeedLevel::STOP;
        }
        let per = i32::from(self.counts_per_level.max(1));
        let magnitude = ((excess + per - 1) / per).min(i32::from(SpeedLevel::MAX));
        SpeedLevel((magnitude * delta.signum()) as i8)
    }

    /// The nearest level for a rim speed, m/s (not yet checked against a safe limit).
    pub fn level_for_speed(&self, speed_mps: f64) -> SpeedLevel {
        let steps = (speed_mps / self.level_speed_mps).round();
        let clamped = steps.clamp(-f64::from(SpeedLevel::MAX), f64::from(SpeedLevel::MAX));
        SpeedLevel(clamped as i8)
    }

    /// The rim speed of a level, m/s.
    pub fn speed_mps(&self, level: SpeedLevel) -> f64 {
        f64::from(level.get()) * self.level_speed_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_speed_level_maps_to_a_position_that_reads_back_as_the_same_level() {
        let cal = DriveCalibration::default();
        for n in -10..=10 {
            let level = SpeedLevel::new(n).unwrap();
            assert_eq!(cal.level(cal.position(level)), level, "level {n}");
        }
    }

    #[test]
    fn cruise_speed_of_eight_centimetres_per_second_is_level_four() {
        let cal = DriveCalibration::default();
        assert_eq!(cal.level_for_speed(0.08).get(), 4);
        assert_eq!(cal.level_for_speed(-0.08).get(), -4);
    }

    #[test]
    fn positions_inside_the_stop_band_and_the_off_pulse_read_as_stop() {
        let cal = DriveCalibration::default();
        for p in [0u8, 118, 128, 138] {
            assert_eq!(cal.level(ServoPosition(p)), SpeedLevel::STOP, "p = {p}");
        }
        assert_eq!(cal.level(ServoPosition(139)).get(), 1);
        assert_eq!(cal.level(ServoPosition(117)).get(), -1);
        assert_eq!(cal.level(ServoPosition(255)).get(), 10);
    }

    #[test]
    fn ninety_degrees_of_steering_is_127_counts_from_neutral() {
        let cal = SteeringCalibration::default();
        let left = cal.position(SteeringAngle(90f64.to_radians()));
        assert_eq!(left, ServoPosition(255));
        let right = cal.position(SteeringAngle(-45f64.to_radians()));
        assert_eq!(right, ServoPosition(65));
        let back = cal.angle(right).0.to_degrees();
        assert!((back + 44.65).abs() < 0.01, "{back}");
    }

    #[test]
    fn a_nan_or_infinite_steering_angle_has_no_position_and_never_maps_to_pulses_off() {
        let cal = SteeringCalibration::default();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(cal.try_position(SteeringAngle(bad)), None, "{bad}");
            assert_eq!(cal.position(SteeringAngle(bad)), ServoPosition::NEUTRAL);
        }
        assert_eq!(
            cal.try_position(SteeringAngle(0.0)),
            Some(ServoPosition::NEUTRAL)
        );
    }

    #[test]
    fn servo_ids_outside_one_to_eight_are_rejected() {
        assert!(ServoId::new(0).is_none());
        assert!(ServoId::new(9).is_none());
        assert_eq!(ServoId::new(8).map(ServoId::get), Some(8));
    }
}

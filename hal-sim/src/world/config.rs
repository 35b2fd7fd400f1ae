//! The world file: rover geometry, ground, obstacles, device settings and faults.
//!
//! Every key has a default, so an empty file (or [`World::default`]) is the built-in
//! world. `examples/world.toml` documents every key. Defaults come from
//! `shared/spec/devices.md`; values marked (assumed) there are the same here.

use std::path::Path;

use serde::Deserialize;

use crate::error::WorldError;
use crate::world::array_keys;
use crate::world::faults::Faults;

/// A whole simulated world, deserialised from TOML. [`World::default`] is the
/// built-in world (with its objects); a file that lists no `[[objects]]` has none.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct World {
    /// Where the rover starts.
    pub start: StartPose,
    /// Rover geometry and drive calibration.
    pub rover: RoverGeometry,
    /// Wheel slip on the ground.
    pub slip: SlipConfig,
    /// Wheel encoders.
    pub encoders: EncoderConfig,
    /// IMU sensor model.
    pub imu: ImuConfig,
    /// 3DM-GX1 protocol settings.
    pub gx1: Gx1Config,
    /// SV203 pair settings.
    pub sv203: Sv203Config,
    /// Counter board settings.
    pub counter: CounterConfig,
    /// Stereo cameras.
    pub camera: CameraConfig,
    /// What the ground looks like to the cameras.
    pub ground: GroundConfig,
    /// Fixed-step integration.
    pub physics: PhysicsConfig,
    /// Coloured objects on the ground.
    #[serde(default)]
    pub objects: Vec<ObstacleObject>,
    /// Fault injection active from the start.
    pub faults: WorldFaults,
    /// Serial-line behaviour common to the pty devices.
    pub serial: SerialConfig,
}

/// Serial-line behaviour common to the pty devices.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SerialConfig {
    /// Garble every byte while the line rate the host set on its port differs from
    /// the device's, as a real UART would (catches a driver that forgets to switch).
    pub enforce_host_baud: bool,
}

impl Default for SerialConfig {
    fn default() -> Self {
        Self {
            enforce_host_baud: true,
        }
    }
}

/// Initial pose in the world frame.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct StartPose {
    /// Towards magnetic north (world +x), metres.
    pub x: f64,
    /// Towards west (world +y), metres.
    pub y: f64,
    /// Heading, radians, counter-clockwise from +x.
    pub heading: f64,
}

/// Rover geometry and the drive servos' speed-level mapping (devices.md, geometry).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RoverGeometry {
    /// Distance between neighbouring wheel axles (front-middle, middle-rear), metres.
    pub axle_spacing_m: f64,
    /// Distance between left and right wheel centres, metres.
    pub track_m: f64,
    /// Rim speed of one speed level, m/s.
    pub speed_per_level_mps: f64,
    /// |p - 128| at or below this is stop.
    pub stop_band: u8,
    /// Position counts per speed level above the stop band.
    pub counts_per_level: u8,
    /// Highest speed level the servo has.
    pub max_level: u8,
    /// Steering servo counts per degree.
    pub steer_counts_per_degree: f64,
    /// Servo slew rate, position counts per second.
    pub servo_slew_counts_per_s: f64,
}

impl Default for RoverGeometry {
    fn default() -> Self {
        Self {
            axle_spacing_m: 0.18,
            track_m: 0.30,
            speed_per_level_mps: 0.02,
            stop_band: 10,
            counts_per_level: 4,
            max_level: 10,
            steer_counts_per_degree: 1.411,
            servo_slew_counts_per_s: 400.0,
        }
    }
}

/// Wheel slip: grows with curvature and ground roughness (thesis §6.4: tight turns
/// "provoke slippage and errors in the orientation estimation").
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SlipConfig {
    /// Longitudinal slip fraction per unit of (curvature x track), dimensionless.
    pub turn_gain: f64,
    /// Yaw-rate loss fraction per unit of (curvature x track): skid in tight turns.
    pub turn_yaw_loss: f64,
    /// Standard deviation of the random longitudinal slip fraction (rough ground).
    pub rough_slip: f64,
    /// Yaw-rate disturbance per metre travelled, rad/m standard deviation.
    pub rough_yaw_per_m: f64,
    /// Correlation time of the random slip processes, seconds.
    pub correlation_s: f64,
}

impl Default for SlipConfig {
    fn default() -> Self {
        Self {
            turn_gain: 0.08,
            turn_yaw_loss: 0.10,
            rough_slip: 0.02,
            rough_yaw_per_m: 0.02,
            correlation_s: 1.0,
        }
    }
}

impl SlipConfig {
    /// No slip at all: the rover follows the ideal kinematics (for closed-form tests).
    pub fn none() -> Self {
        Self {
            turn_gain: 0.0,
            turn_yaw_loss: 0.0,
            rough_slip: 0.0,
            rough_yaw_per_m: 0.0,
            correlation_s: 1.0,
        }
    }
}

/// Wheel encoders (devices.md §3).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// Wheel travel per count, metres (thesis §5.2.2: 1.866 mm measured).
    pub metres_per_count: f64,
    /// Wheels (1-6, FL ML RL FR MR RR) whose encoder gives no pulses.
    pub dead: Vec<u8>,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self {
            metres_per_count: 0.001866,
            dead: Vec::new(),
        }
    }
}

/// IMU sensor model.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ImuConfig {
    /// Indoors the magnetometer is corrupted by the building (thesis §6.3).
    pub indoor: bool,
    /// Largest heading error of the corrupted magnetometer indoors, degrees.
    pub indoor_mag_error_deg: f64,
    /// Sign of the IMU yaw axis relative to the rover's (-1: reversed mounting).
    pub yaw_sign: f64,
    /// Gyro white noise, rad/s standard deviation per sample.
    pub gyro_noise_rad_s: f64,
    /// Gyro bias before a bias capture, rad/s, IMU axes.
    #[serde(deserialize_with = "array_keys::gyro_bias")]
    pub gyro_bias_rad_s: [f64; 3],
    /// Bias left after a bias capture (0x06), fraction of the original bias.
    pub bias_after_capture: f64,
    /// Bias instability: random walk of the gyro bias, rad/s per square-root second.
    /// It is what makes heading from integrated rates drift indoors (thesis §6.3).
    pub gyro_bias_walk: f64,
    /// Accelerometer noise, g standard deviation.
    pub accel_noise_g: f64,
    /// Magnetometer noise, gauss standard deviation.
    pub mag_noise_gauss: f64,
    /// Horizontal component of the earth field, gauss. It points along world +x,
    /// which makes +x magnetic north: IMU yaw 0 means the rover faces +x.
    pub field_horizontal_gauss: f64,
    /// Vertical (downward) component of the earth field, gauss.
    pub field_down_gauss: f64,
    /// Noise on the instantaneous (magnetometer-derived) yaw, degrees.
    pub yaw_noise_deg: f64,
    /// Temperature the unit reports, degrees Celsius.
    pub temperature_c: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            indoor: false,
            indoor_mag_error_deg: 40.0,
            yaw_sign: -1.0,
            gyro_noise_rad_s: 0.003,
            gyro_bias_rad_s: [0.002, -0.001, 0.004],
            bias_after_capture: 0.05,
            gyro_bias_walk: 0.0002,
            accel_noise_g: 0.004,
            mag_noise_gauss: 0.002,
            field_horizontal_gauss: 0.2,
            field_down_gauss: 0.45,
            yaw_noise_deg: 0.5,
            temperature_c: 25.0,
        }
    }
}

/// 3DM-GX1 protocol settings (devices.md §2).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Gx1Config {
    /// Serial number served by 0xF1.
    pub serial_number: u16,
    /// Firmware version served by 0xF0 (3103 = 3.1.03).
    pub firmware: u16,
    /// Duration of a gyro bias capture (0x06), seconds; seconds on the real unit.
    pub bias_capture_s: f64,
    /// Continuous-mode output rate, Hz (assumed 100 Hz).
    pub continuous_rate_hz: f64,
    /// A multi-byte command whose next byte is later than this is discarded, seconds.
    pub partial_command_timeout_s: f64,
}

impl Default for Gx1Config {
    fn default() -> Self {
        Self {
            serial_number: 1234,
            firmware: 3103,
            bias_capture_s: 0.5,
            continuous_rate_hz: 100.0,
            partial_command_timeout_s: 0.1,
        }
    }
}

/// SV203 pair settings (devices.md §1).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Sv203Config {
    /// Board ids of the two boards on the line.
    #[serde(deserialize_with = "array_keys::board_ids")]
    pub board_ids: [u8; 2],
    /// Idle time a board needs after a line before the next one, milliseconds.
    pub min_line_gap_ms: f64,
    /// How far short of `min_line_gap_ms` a line may start and still be accepted,
    /// milliseconds (0-3). The emulator times a byte from when it reads it off the
    /// pty, so a scheduler delay on a loaded machine moves one line's end later and
    /// shortens the gap before the next; a real board sees no such delay. Lines
    /// accepted inside the slack are counted as near misses.
    pub gap_slack_ms: f64,
    /// Longest accepted line, characters before the CR.
    pub max_line_chars: usize,
    /// Values the A/D channels 1-5 read, per board (0-255).
    #[serde(deserialize_with = "array_keys::adc")]
    pub adc: [[u8; 5]; 2],
}

impl Default for Sv203Config {
    fn default() -> Self {
        Self {
            board_ids: [1, 2],
            min_line_gap_ms: 3.0,
            gap_slack_ms: 0.5,
            max_line_chars: 20,
            adc: [[200, 128, 0, 0, 0], [0, 0, 0, 0, 0]],
        }
    }
}

/// Counter board settings (devices.md §3).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CounterConfig {
    /// ISA base port.
    pub base: u16,
    /// 5 or 10 counters (one or two AM9513A chips).
    pub counters: u8,
    /// Byte the digital input port reads.
    pub dio_inputs: u8,
}

impl Default for CounterConfig {
    fn default() -> Self {
        Self {
            base: 0x300,
            counters: 10,
            dio_inputs: 0,
        }
    }
}

/// Stereo pair on the pan-tilt unit.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Height of the pan-tilt axes above the ground, metres.
    pub height_m: f64,
    /// Pan-tilt unit position ahead of the rover centre, metres.
    pub forward_m: f64,
    /// Distance between the two cameras, metres.
    pub baseline_m: f64,
    /// Tilt at servo neutral, degrees (negative looks down).
    pub tilt_neutral_deg: f64,
    /// Lighting variation.
    pub lighting: LightingConfig,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            focal_px: 500.0,
            height_m: 0.45,
            forward_m: 0.10,
            baseline_m: 0.12,
            tilt_neutral_deg: -20.0,
            lighting: LightingConfig::default(),
        }
    }
}

/// Lighting of rendered frames.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct LightingConfig {
    /// Mean brightness factor.
    pub brightness: f64,
    /// Peak-to-peak brightness change over time (slow clouds), fraction.
    pub variation: f64,
    /// Period of the brightness change, seconds.
    pub period_s: f64,
    /// Sun azimuth, degrees counter-clockwise from +x.
    pub sun_azimuth_deg: f64,
    /// Sun elevation, degrees.
    pub sun_elevation_deg: f64,
    /// Per-pixel sensor noise, 8-bit levels standard deviation.
    pub pixel_noise: f64,
}

impl Default for LightingConfig {
    fn default() -> Self {
        Self {
            brightness: 1.0,
            variation: 0.3,
            period_s: 60.0,
            sun_azimuth_deg: 30.0,
            sun_elevation_deg: 50.0,
            pixel_noise: 3.0,
        }
    }
}

/// What the ground looks like: a base colour broken into coarse patches and fine
/// grain, so that stereo matching has texture to work on.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct GroundConfig {
    /// Mean colour in full light, 8-bit RGB.
    #[serde(deserialize_with = "array_keys::ground_color")]
    pub color: [u8; 3],
    /// Size of the coarse patches, metres.
    pub patch_m: f64,
    /// Size of the fine grain, metres.
    pub grain_m: f64,
    /// Strength of the texture: 0 is a flat colour, 1 the default sand (patches
    /// change the brightness by up to +-12.5 %, grain by +-7.5 %).
    pub texture: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            color: [150, 135, 110],
            patch_m: 0.1,
            grain_m: 0.02,
            texture: 1.0,
        }
    }
}

/// Fixed-step integration.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Integration rate, Hz.
    pub step_hz: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self { step_hz: 200.0 }
    }
}

/// What an object on the ground looks like.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// An upright cylinder (a cup).
    Cup,
    /// A sphere resting on the ground (a beacon ball).
    Ball,
}

/// A coloured object on the ground.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleObject {
    /// Shape.
    pub kind: ObjectKind,
    /// Centre, world x, metres.
    pub x: f64,
    /// Centre, world y, metres.
    pub y: f64,
    /// Radius, metres.
    pub radius_m: f64,
    /// Height (cups only; a ball's is twice its radius), metres.
    #[serde(default)]
    pub height_m: f64,
    /// Colour, 8-bit RGB.
    #[serde(deserialize_with = "array_keys::object_color")]
    pub color: [u8; 3],
}

/// Faults active from the start, per device.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct WorldFaults {
    /// SV203 line.
    pub sv203: Faults,
    /// 3DM-GX1 line.
    pub gx1: Faults,
    /// Counter board bus.
    pub counter: Faults,
}

impl Default for World {
    /// The built-in world: two red cups and the orange beacon ball ahead of the rover.
    fn default() -> Self {
        World {
            objects: World::builtin_objects(),
            ..World::empty()
        }
    }
}

impl World {
    /// Parses and validates a world from TOML text.
    pub fn from_toml_str(s: &str) -> Result<World, WorldError> {
        let world: World = toml::from_str(s).map_err(|e| WorldError::Parse(one_line(&e, s)))?;
        world.validate()?;
        Ok(world)
    }

    /// Reads, parses and validates a world file.
    pub fn load(path: &Path) -> Result<World, WorldError> {
        let text = std::fs::read_to_string(path).map_err(|e| WorldError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        World::from_toml_str(&text).map_err(|e| e.in_file(path))
    }

    /// The built-in world with no objects on the ground.
    pub fn empty() -> World {
        World {
            start: StartPose::default(),
            rover: RoverGeometry::default(),
            slip: SlipConfig::default(),
            encoders: EncoderConfig::default(),
            imu: ImuConfig::default(),
            gx1: Gx1Config::default(),
            sv203: Sv203Config::default(),
            counter: CounterConfig::default(),
            camera: CameraConfig::default(),
            ground: GroundConfig::default(),
            physics: PhysicsConfig::default(),
            objects: Vec::new(),
            faults: WorldFaults::default(),
            serial: SerialConfig::default(),
        }
    }

    /// The objects of the built-in world.
    pub fn builtin_objects() -> Vec<ObstacleObject> {
        vec![
            ObstacleObject {
                kind: ObjectKind::Cup,
                x: 1.5,
                y: 0.3,
                radius_m: 0.045,
                height_m: 0.11,
                color: [200, 20, 25],
            },
            ObstacleObject {
                kind: ObjectKind::Cup,
                x: 2.2,
                y: -0.4,
                radius_m: 0.045,
                height_m: 0.11,
                color: [200, 20, 25],
            },
            ObstacleObject {
                kind: ObjectKind::Ball,
                x: 3.0,
                y: 0.0,
                radius_m: 0.10,
                height_m: 0.0,
                color: [250, 120, 10],
            },
        ]
    }
}

/// A TOML error as one line, `line L, column C: message`: the error's own Display
/// quotes the offending line with a caret under it, several lines that do not fit
/// the one-line error the binary prints.
fn one_line(e: &toml::de::Error, text: &str) -> String {
    let message = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let line_start = before.rfind('\n').map_or(0, |i| i + 1);
            let column = before[line_start..].chars().count() + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_error(text: &str) -> String {
        World::from_toml_str(text)
            .expect_err("the world should be refused")
            .to_string()
    }

    #[test]
    fn a_misspelt_key_is_one_line_naming_the_key_and_its_place() {
        let err = parse_error("[rover]\ntrack_m = 0.3\naxle_spacin_m = 0.2\n");
        assert!(!err.contains('\n'), "{err}");
        assert!(err.contains("`axle_spacin_m`"), "{err}");
        assert!(err.contains("line 3, column 1"), "{err}");
    }

    #[test]
    fn syntax_and_type_errors_are_one_line_with_their_place() {
        for (text, place) in [
            ("[gx1]\nbias_capture_s = = 1\n", "line 2, column 18"),
            ("[gx1]\nbias_capture_s = \"long\"\n", "line 2, column 18"),
            ("[imu]\nindoor = true\n[imu]\n", "line 3, column 1"),
        ] {
            let err = parse_error(text);
            assert!(!err.contains('\n'), "{text:?}: {err}");
            assert!(err.contains(place), "{text:?}: {err}");
        }
    }
}

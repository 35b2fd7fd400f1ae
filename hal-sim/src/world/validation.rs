//! Validation of a world at load: every value a lab could get wrong is checked, and
//! the error names the key.
//!
//! Every float must be finite and inside a range a real rover could have: an `inf`
//! or `NaN` would otherwise reach the device threads (`Duration::from_secs_f64`
//! panics on it) or turn the rover's pose into NaN.

use std::f64::consts::TAU;

use crate::error::WorldError;
use crate::world::config::{ObjectKind, World};

/// Farthest a position in the world may be from the origin, metres.
const MAX_DISTANCE_M: f64 = 10_000.0;
/// Longest duration a timing key may have, seconds.
const MAX_DELAY_S: f64 = 60.0;
/// Most objects a world may have: every camera pixel is tested against each.
pub(crate) const MAX_OBJECTS: usize = 256;

/// The values a float key may take.
#[derive(Debug, Clone, Copy)]
enum Range {
    /// `lo <= v <= hi`.
    Closed(f64, f64),
    /// `0 < v <= hi`.
    Positive(f64),
}

impl Range {
    fn contains(self, v: f64) -> bool {
        match self {
            Range::Closed(lo, hi) => (lo..=hi).contains(&v),
            Range::Positive(hi) => v > 0.0 && v <= hi,
        }
    }

    fn describe(self) -> String {
        match self {
            Range::Closed(lo, hi) => format!("must be a number from {lo} to {hi}"),
            Range::Positive(hi) => format!("must be a number above 0 and at most {hi}"),
        }
    }
}

/// Checks one float key.
fn check(key: &str, v: f64, range: Range) -> Result<(), WorldError> {
    if range.contains(v) {
        return Ok(());
    }
    Err(WorldError::Invalid {
        key: key.into(),
        why: format!("{}, got {v}", range.describe()),
    })
}

fn invalid(key: &str, why: &str) -> Result<(), WorldError> {
    Err(WorldError::Invalid {
        key: key.into(),
        why: why.into(),
    })
}

impl World {
    /// Checks every value a lab could get wrong; the error names the key.
    pub fn validate(&self) -> Result<(), WorldError> {
        self.validate_floats()?;
        self.validate_integers()?;
        if self.objects.len() > MAX_OBJECTS {
            return invalid(
                "objects",
                &format!(
                    "has {} objects: at most {MAX_OBJECTS} (each costs every camera pixel a test)",
                    self.objects.len()
                ),
            );
        }
        for (i, o) in self.objects.iter().enumerate() {
            let key = |k: &str| format!("objects[{i}].{k}");
            check(
                &key("x"),
                o.x,
                Range::Closed(-MAX_DISTANCE_M, MAX_DISTANCE_M),
            )?;
            check(
                &key("y"),
                o.y,
                Range::Closed(-MAX_DISTANCE_M, MAX_DISTANCE_M),
            )?;
            check(&key("radius_m"), o.radius_m, Range::Positive(100.0))?;
            let height = match o.kind {
                ObjectKind::Cup => Range::Positive(100.0),
                // A ball's height is twice its radius; the key is ignored.
                ObjectKind::Ball => Range::Closed(0.0, 100.0),
            };
            check(&key("height_m"), o.height_m, height)?;
        }
        for (name, f) in [
            ("sv203", &self.faults.sv203),
            ("gx1", &self.faults.gx1),
            ("counter", &self.faults.counter),
        ] {
            f.validate().map_err(|why| WorldError::Invalid {
                key: format!("faults.{name}"),
                why,
            })?;
        }
        Ok(())
    }

    /// Every float key of the world, its value and its range.
    fn float_keys(&self) -> Vec<(String, f64, Range)> {
        use Range::{Closed, Positive};
        let (s, g, sl, i, x, c) = (
            &self.start,
            &self.rover,
            &self.slip,
            &self.imu,
            &self.gx1,
            &self.camera,
        );
        let l = &c.lighting;
        let d = MAX_DISTANCE_M;
        let keys = [
            ("start.x", s.x, Closed(-d, d)),
            ("start.y", s.y, Closed(-d, d)),
            ("start.heading", s.heading, Closed(-TAU, TAU)),
            ("rover.axle_spacing_m", g.axle_spacing_m, Positive(10.0)),
            ("rover.track_m", g.track_m, Positive(10.0)),
            (
                "rover.speed_per_level_mps",
                g.speed_per_level_mps,
                Closed(0.0, 10.0),
            ),
            (
                "rover.steer_counts_per_degree",
                g.steer_counts_per_degree,
                Positive(100.0),
            ),
            (
                "rover.servo_slew_counts_per_s",
                g.servo_slew_counts_per_s,
                Positive(1e6),
            ),
            ("slip.turn_gain", sl.turn_gain, Closed(0.0, 10.0)),
            ("slip.turn_yaw_loss", sl.turn_yaw_loss, Closed(0.0, 10.0)),
            ("slip.rough_slip", sl.rough_slip, Closed(0.0, 1.0)),
            (
                "slip.rough_yaw_per_m",
                sl.rough_yaw_per_m,
                Closed(0.0, 10.0),
            ),
            ("slip.correlation_s", sl.correlation_s, Positive(3600.0)),
            (
                "encoders.metres_per_count",
                self.encoders.metres_per_count,
                Positive(1.0),
            ),
            (
                "imu.indoor_mag_error_deg",
                i.indoor_mag_error_deg,
                Closed(0.0, 180.0),
            ),
            ("imu.yaw_sign", i.yaw_sign, Closed(-1.0, 1.0)),
            (
                "imu.gyro_noise_rad_s",
                i.gyro_noise_rad_s,
                Closed(0.0, 10.0),
            ),
            (
                "imu.bias_after_capture",
                i.bias_after_capture,
                Closed(0.0, 1.0),
            ),
            ("imu.gyro_bias_walk", i.gyro_bias_walk, Closed(0.0, 1.0)),
            ("imu.accel_noise_g", i.accel_noise_g, Closed(0.0, 10.0)),
            ("imu.mag_noise_gauss", i.mag_noise_gauss, Closed(0.0, 10.0)),
            (
                "imu.field_horizontal_gauss",
                i.field_horizontal_gauss,
                Closed(-10.0, 10.0),
            ),
            (
                "imu.field_down_gauss",
                i.field_down_gauss,
                Closed(-10.0, 10.0),
            ),
            ("imu.yaw_noise_deg", i.yaw_noise_deg, Closed(0.0, 180.0)),
            ("imu.temperature_c", i.temperature_c, Closed(-100.0, 200.0)),
            (
                "gx1.bias_capture_s",
                x.bias_capture_s,
                Closed(0.0, MAX_DELAY_S),
            ),
            (
                "gx1.continuous_rate_hz",
                x.continuous_rate_hz,
                Positive(1000.0),
            ),
            (
                "gx1.partial_command_timeout_s",
                x.partial_command_timeout_s,
                Positive(MAX_DELAY_S),
            ),
            (
                "sv203.min_line_gap_ms",
                self.sv203.min_line_gap_ms,
                Closed(0.0, 1000.0),
            ),
            (
                "sv203.gap_slack_ms",
                self.sv203.gap_slack_ms,
                Closed(0.0, 3.0),
            ),
            ("camera.focal_px", c.focal_px, Positive(1e5)),
            ("camera.height_m", c.height_m, Closed(0.0, 100.0)),
            ("camera.forward_m", c.forward_m, Closed(-10.0, 10.0)),
            ("camera.baseline_m", c.baseline_m, Closed(0.0, 10.0)),
            (
                "camera.tilt_neutral_deg",
                c.tilt_neutral_deg,
                Closed(-90.0, 90.0),
            ),
            (
                "camera.lighting.brightness",
                l.brightness,
                Closed(0.0, 100.0),
            ),
            ("camera.lighting.variation", l.variation, Closed(0.0, 10.0)),
            ("camera.lighting.period_s", l.period_s, Positive(1e6)),
            (
                "camera.lighting.sun_azimuth_deg",
                l.sun_azimuth_deg,
                Closed(-360.0, 360.0),
            ),
            (
                "camera.lighting.sun_elevation_deg",
                l.sun_elevation_deg,
                Closed(-90.0, 90.0),
            ),
            (
                "camera.lighting.pixel_noise",
                l.pixel_noise,
                Closed(0.0, 255.0),
            ),
            ("ground.patch_m", self.ground.patch_m, Positive(100.0)),
            ("ground.grain_m", self.ground.grain_m, Positive(100.0)),
            ("ground.texture", self.ground.texture, Closed(0.0, 4.0)),
            (
                "physics.step_hz",
                self.physics.step_hz,
                Closed(10.0, 10_000.0),
            ),
        ];
        let bias = i.gyro_bias_rad_s.map(|b| (b, Closed(-10.0, 10.0)));
        let mut out: Vec<(String, f64, Range)> = keys
            .into_iter()
            .map(|(k, v, r)| (k.to_string(), v, r))
            .collect();
        for (n, (v, r)) in bias.into_iter().enumerate() {
            out.push((format!("imu.gyro_bias_rad_s[{n}]"), v, r));
        }
        out
    }

    fn validate_floats(&self) -> Result<(), WorldError> {
        for (key, v, range) in self.float_keys() {
            check(&key, v, range)?;
        }
        if self.imu.yaw_sign != 1.0 && self.imu.yaw_sign != -1.0 {
            return invalid("imu.yaw_sign", "must be 1 or -1");
        }
        Ok(())
    }

    fn validate_integers(&self) -> Result<(), WorldError> {
        let g = &self.rover;
        if g.counts_per_level == 0 || g.max_level == 0 {
            return invalid("rover.counts_per_level / max_level", "must be positive");
        }
        let dead = &self.encoders.dead;
        if let Some(w) = dead.iter().find(|w| !(1..=6).contains(*w)) {
            return invalid(
                "encoders.dead",
                &format!("wheel {w} does not exist: use 1-6 (FL ML RL FR MR RR)"),
            );
        }
        if let Some(w) = dead
            .iter()
            .enumerate()
            .find_map(|(i, w)| dead[..i].contains(w).then_some(w))
        {
            return invalid(
                "encoders.dead",
                &format!("lists wheel {w} twice: name each dead wheel once"),
            );
        }
        if self.sv203.board_ids.contains(&0) || self.sv203.board_ids[0] == self.sv203.board_ids[1] {
            return invalid(
                "sv203.board_ids",
                "must be two different ids in 1-255 (0 addresses every board)",
            );
        }
        if self.sv203.max_line_chars == 0 {
            return invalid("sv203.max_line_chars", "must be positive");
        }
        if self.counter.counters != 5 && self.counter.counters != 10 {
            return invalid(
                "counter.counters",
                "must be 5 or 10 (one or two AM9513A chips)",
            );
        }
        if self.counter.base & 0x7 != 0 || self.counter.base > 0x3F8 {
            return invalid(
                "counter.base",
                "must be an ISA port in 0x000-0x3F8 aligned to 8",
            );
        }
        let c = &self.camera;
        if c.width == 0 || c.height == 0 || c.width > 4096 || c.height > 4096 {
            return invalid(
                "camera.width / height",
                "must be positive (at most 4096 pixels)",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(toml: &str) -> String {
        World::from_toml_str(toml)
            .expect_err("the world should be refused")
            .to_string()
    }

    #[test]
    fn infinite_timings_that_would_panic_a_device_thread_are_refused_by_name() {
        for (section, key) in [
            ("gx1", "partial_command_timeout_s"),
            ("gx1", "bias_capture_s"),
            ("sv203", "min_line_gap_ms"),
            ("sv203", "gap_slack_ms"),
        ] {
            for value in ["inf", "1e300", "nan", "-1.0"] {
                let err = error_of(&format!("[{section}]\n{key} = {value}\n"));
                assert!(err.contains(&format!("`{section}.{key}`")), "{err}");
                assert!(!err.contains('\n'), "{err}");
            }
        }
    }

    #[test]
    fn a_gap_slack_beyond_the_3_ms_gap_is_refused_by_name() {
        let err = error_of("[sv203]\ngap_slack_ms = 3.5\n");
        assert!(err.contains("`sv203.gap_slack_ms`"), "{err}");
        let w = World::from_toml_str("[sv203]\ngap_slack_ms = 3.0\n").expect("3 ms is allowed");
        assert_eq!(w.sv203.gap_slack_ms, 3.0);
    }

    #[test]
    fn a_non_finite_value_in_any_float_key_is_refused_by_name() {
        for (key, _, _) in World::default().float_keys() {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300] {
                let mut w = World::default();
                let slot = w.float_slot(&key);
                *slot = bad;
                let err = w.validate().expect_err(&format!("{key} = {bad}"));
                assert!(
                    err.to_string().contains(&format!("`{key}`")),
                    "{key}: {err}"
                );
            }
        }
    }

    #[test]
    fn nan_poses_and_objects_are_refused() {
        assert!(error_of("[start]\nx = nan\n").contains("`start.x`"));
        assert!(error_of("[slip]\nturn_gain = inf\n").contains("`slip.turn_gain`"));
        assert!(error_of("[imu]\ngyro_bias_walk = nan\n").contains("`imu.gyro_bias_walk`"));
        assert!(error_of("[camera]\nheight_m = inf\n").contains("`camera.height_m`"));
        let err = error_of(
            "[[objects]]\nkind = \"ball\"\nx = nan\ny = 0.0\nradius_m = 0.1\ncolor = [1, 2, 3]\n",
        );
        assert!(err.contains("`objects[0].x`"), "{err}");
    }

    #[test]
    fn a_dead_encoder_list_with_a_wheel_twice_or_one_that_does_not_exist_is_refused() {
        for (list, says) in [("[2, 4, 2]", "wheel 2 twice"), ("[1, 7]", "wheel 7")] {
            let err = error_of(&format!("[encoders]\ndead = {list}\n"));
            assert!(
                err.contains("`encoders.dead`") && err.contains(says),
                "{err}"
            );
        }
        let w = World::from_toml_str("[encoders]\ndead = [2, 4, 6]\n").expect("valid");
        assert_eq!(w.encoders.dead, [2, 4, 6]);
    }

    #[test]
    fn a_world_with_more_objects_than_the_camera_can_afford_is_refused() {
        let mut w = World::default();
        w.objects = vec![w.objects[0]; MAX_OBJECTS];
        w.validate().expect("256 objects are allowed");
        w.objects.push(w.objects[0]);
        let err = w.validate().expect_err("257 are not").to_string();
        assert!(err.contains("`objects`") && err.contains("257"), "{err}");
    }

    #[test]
    fn the_built_in_world_is_valid() {
        World::default().validate().expect("valid");
        World::empty().validate().expect("valid");
    }

    impl World {
        /// The field behind a key of [`World::float_keys`], to set it in a test.
        fn float_slot(&mut self, key: &str) -> &mut f64 {
            let i = &mut self.imu;
            match key {
                "start.x" => &mut self.start.x,
                "start.y" => &mut self.start.y,
                "start.heading" => &mut self.start.heading,
                "rover.axle_spacing_m" => &mut self.rover.axle_spacing_m,
                "rover.track_m" => &mut self.rover.track_m,
                "rover.speed_per_level_mps" => &mut self.rover.speed_per_level_mps,
                "rover.steer_counts_per_degree" => &mut self.rover.steer_counts_per_degree,
                "rover.servo_slew_counts_per_s" => &mut self.rover.servo_slew_counts_per_s,
                "slip.turn_gain" => &mut self.slip.turn_gain,
                "slip.turn_yaw_loss" => &mut self.slip.turn_yaw_loss,
                "slip.rough_slip" => &mut self.slip.rough_slip,
                "slip.rough_yaw_per_m" => &mut self.slip.rough_yaw_per_m,
                "slip.correlation_s" => &mut self.slip.correlation_s,
                "encoders.metres_per_count" => &mut self.encoders.metres_per_count,
                "imu.indoor_mag_error_deg" => &mut i.indoor_mag_error_deg,
                "imu.yaw_sign" => &mut i.yaw_sign,
                "imu.gyro_noise_rad_s" => &mut i.gyro_noise_rad_s,
                "imu.bias_after_capture" => &mut i.bias_after_capture,
                "imu.gyro_bias_walk" => &mut i.gyro_bias_walk,
                "imu.accel_noise_g" => &mut i.accel_noise_g,
                "imu.mag_noise_gauss" => &mut i.mag_noise_gauss,
                "imu.field_horizontal_gauss" => &mut i.field_horizontal_gauss,
                "imu.field_down_gauss" => &mut i.field_down_gauss,
                "imu.yaw_noise_deg" => &mut i.yaw_noise_deg,
                "imu.temperature_c" => &mut i.temperature_c,
                "imu.gyro_bias_rad_s[0]" => &mut i.gyro_bias_rad_s[0],
                "imu.gyro_bias_rad_s[1]" => &mut i.gyro_bias_rad_s[1],
                "imu.gyro_bias_rad_s[2]" => &mut i.gyro_bias_rad_s[2],
                "gx1.bias_capture_s" => &mut self.gx1.bias_capture_s,
                "gx1.continuous_rate_hz" => &mut self.gx1.continuous_rate_hz,
                "gx1.partial_command_timeout_s" => &mut self.gx1.partial_command_timeout_s,
                "sv203.min_line_gap_ms" => &mut self.sv203.min_line_gap_ms,
                "sv203.gap_slack_ms" => &mut self.sv203.gap_slack_ms,
                "camera.focal_px" => &mut self.camera.focal_px,
                "camera.height_m" => &mut self.camera.height_m,
                "camera.forward_m" => &mut self.camera.forward_m,
                "camera.baseline_m" => &mut self.camera.baseline_m,
                "camera.tilt_neutral_deg" => &mut self.camera.tilt_neutral_deg,
                "camera.lighting.brightness" => &mut self.camera.lighting.brightness,
                "camera.lighting.variation" => &mut self.camera.lighting.variation,
                "camera.lighting.period_s" => &mut self.camera.lighting.period_s,
                "camera.lighting.sun_azimuth_deg" => &mut self.camera.lighting.sun_azimuth_deg,
                "camera.lighting.sun_elevation_deg" => &mut self.camera.lighting.sun_elevation_deg,
                "camera.lighting.pixel_noise" => &mut self.camera.lighting.pixel_noise,
                "physics.step_hz" => &mut self.physics.step_hz,
                "ground.patch_m" => &mut self.ground.patch_m,
                "ground.grain_m" => &mut self.ground.grain_m,
                "ground.texture" => &mut self.ground.texture,
                other => panic!("no slot for {other}: add it here"),
            }
        }
    }
}

//! IMU sensor model: what the 3DM-GX1's sensors read on the simulated rover.
//!
//! IMU axes: x forward, y and z mirrored by the mounting so that the yaw axis is
//! reversed (`yaw_sign = -1`, devices.md §2): the z rate is `yaw_sign` times the
//! rover's yaw rate, the yaw angle `yaw_sign` times the magnetic heading, and the
//! lateral axis is mirrored the same way. On the flat plane roll and pitch are zero;
//! the accelerometer reads +1 g on z at rest and +x when speeding up.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::world::config::ImuConfig;
use crate::world::rover::Kinematics;

/// Standard gravity, m/s^2.
const G: f64 = 9.80665;

/// One set of sensor values in IMU axes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuReading {
    /// Instantaneous magnetic field, gauss.
    pub mag_gauss: [f64; 3],
    /// Instantaneous acceleration, g.
    pub accel_g: [f64; 3],
    /// Angular rate with bias and noise, rad/s.
    pub rate_rad_s: [f64; 3],
    /// Gyro-stabilised (filtered, noise-free) magnetic field, gauss.
    pub stab_mag_gauss: [f64; 3],
    /// Gyro-stabilised acceleration, g.
    pub stab_accel_g: [f64; 3],
    /// Gyro-stabilised roll, pitch, yaw, degrees.
    pub stab_euler_deg: [f64; 3],
    /// Instantaneous roll, pitch, yaw (from accelerometer and magnetometer), degrees.
    pub inst_euler_deg: [f64; 3],
    /// Unit temperature, degrees Celsius.
    pub temperature_c: f64,
}

/// The IMU's sensors: noise, bias, and the corrupted magnetometer indoors.
#[derive(Debug, Clone)]
pub struct ImuModel {
    cfg: ImuConfig,
    bias: [f64; 3],
    rng: ChaCha8Rng,
    /// Phase of the indoor disturbance pattern, from the seed.
    phase: f64,
    /// Time of the last reading, for the bias random walk.
    last_t_s: Option<f64>,
}

impl ImuModel {
    /// A model with its own random stream.
    pub fn new(cfg: ImuConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1AB5_0001);
        let phase = rand::Rng::random_range(&mut rng, 0.0..std::f64::consts::TAU);
        Self {
            bias: cfg.gyro_bias_rad_s,
            cfg,
            rng,
            phase,
            last_t_s: None,
        }
    }

    /// Gyro bias now, rad/s, IMU axes.
    pub fn bias(&self) -> [f64; 3] {
        self.bias
    }

    /// A gyro bias capture (0x06) finished: what is left is a small residual.
    pub fn capture_bias(&mut self) {
        let k = self.cfg.bias_after_capture;
        self.bias = self.bias.map(|b| b * k);
    }

    /// Heading error of the magnetometer at a position: zero outdoors; indoors a smooth
    /// pattern up to `indoor_mag_error_deg` (steel in the building, thesis §6.3).
    pub fn mag_error_rad(&self, x: f64, y: f64) -> f64 {
        if !self.cfg.indoor {
            return 0.0;
        }
        let e = self.cfg.indoor_mag_error_deg.to_radians();
        e * (0.5 + 0.5 * (1.3 * x + self.phase).sin() * (0.9 * y - self.phase).cos())
    }

    fn noise(&mut self, sigma: f64) -> f64 {
        match Normal::new(0.0, sigma) {
            Ok(n) if sigma > 0.0 => n.sample(&mut self.rng),
            _ => 0.0,
        }
    }

    /// Samples the sensors for the rover's motion now.
    pub fn reading(&mut self, k: &Kinematics) -> ImuReading {
        let dt = self.last_t_s.map_or(0.0, |t| (k.t_s - t).max(0.0));
        self.last_t_s = Some(k.t_s);
        let walk = self.cfg.gyro_bias_walk * dt.sqrt();
        for i in 0..3 {
            let n = self.noise(walk);
            self.bias[i] += n;
        }
        let s = self.cfg.yaw_sign;
        let gn = self.cfg.gyro_noise_rad_s;
        let rate = [
            self.bias[0] + self.noise(gn),
            self.bias[1] + self.noise(gn),
            s * k.yaw_rate + self.bias[2] + self.noise(gn),
        ];
        let stab_accel = [k.accel_fwd_mps2 / G, s * k.speed_mps * k.yaw_rate / G, 1.0];
        let an = self.cfg.accel_noise_g;
        let accel = [
            stab_accel[0] + self.noise(an),
            stab_accel[1] + self.noise(an),
            stab_accel[2] + self.noise(an),
        ];
        let psi_m = k.heading + self.mag_error_rad(k.x, k.y);
        let bh = self.cfg.field_horizontal_gauss;
        // The field points along world +x (magnetic north by definition of the
        // world frame); in rover axes it turns by -heading.
        let stab_mag = [
            bh * psi_m.cos(),
            -s * bh * psi_m.sin(),
            self.cfg.field_down_gauss,
        ];
        let mn = self.cfg.mag_noise_gauss;
        let mag = [
            stab_mag[0] + self.noise(mn),
            stab_mag[1] + self.noise(mn),
            stab_mag[2] + self.noise(mn),
        ];
        let yaw_deg = wrap_deg(s * psi_m.to_degrees());
        let yn = self.cfg.yaw_noise_deg;
        let inst = [
            self.noise(yn / 4.0),
            self.noise(yn / 4.0),
            wrap_deg(yaw_deg + self.noise(yn)),
        ];
        ImuReading {
            mag_gauss: mag,
            accel_g: accel,
            rate_rad_s: rate,
            stab_mag_gauss: stab_mag,
            stab_accel_g: stab_accel,
            stab_euler_deg: [0.0, 0.0, yaw_deg],
            inst_euler_deg: inst,
            temperature_c: self.cfg.temperature_c,
        }
    }
}

fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn turning(heading: f64) -> Kinematics {
        Kinematics {
            t_s: 0.0,
            x: 0.0,
            y: 0.0,
            heading,
            yaw_rate: 0.2,
            speed_mps: 0.1,
            accel_fwd_mps2: 0.0,
        }
    }

    #[test]
    fn gyro_z_is_minus_the_rover_yaw_rate_with_the_reversed_mounting() {
        let cfg = ImuConfig {
            gyro_noise_rad_s: 0.0,
            gyro_bias_rad_s: [0.0; 3],
            ..ImuConfig::default()
        };
        let r = ImuModel::new(cfg, 1).reading(&turning(0.0));
        assert_eq!(r.rate_rad_s[2], -0.2);
    }

    #[test]
    fn stabilised_yaw_is_minus_the_heading_outdoors() {
        let r = ImuModel::new(ImuConfig::default(), 1).reading(&turning(1.0));
        assert!((r.stab_euler_deg[2] + 1.0f64.to_degrees()).abs() < 1e-9);
    }

    #[test]
    fn facing_world_x_is_magnetic_north_and_facing_minus_y_reads_east_on_the_compass() {
        let cfg = ImuConfig {
            mag_noise_gauss: 0.0,
            ..ImuConfig::default()
        };
        let north = ImuModel::new(cfg, 1).reading(&turning(0.0));
        // The horizontal field lies along the rover's nose: yaw 0 is north.
        assert!((north.stab_mag_gauss[0] - cfg.field_horizontal_gauss).abs() < 1e-12);
        assert!(north.stab_mag_gauss[1].abs() < 1e-12);
        assert!(north.stab_euler_deg[2].abs() < 1e-9);
        // Turned clockwise a quarter turn (heading -pi/2, world -y): east, bearing +90.
        let east = ImuModel::new(cfg, 1).reading(&turning(-std::f64::consts::FRAC_PI_2));
        assert!((east.stab_euler_deg[2] - 90.0).abs() < 1e-9);
    }

    #[test]
    fn indoor_magnetometer_is_off_by_a_large_error_somewhere() {
        let m = ImuModel::new(
            ImuConfig {
                indoor: true,
                ..ImuConfig::default()
            },
            3,
        );
        let worst = (0..100)
            .map(|i| m.mag_error_rad(i as f64 * 0.1, 0.0).abs())
            .fold(0.0, f64::max);
        assert!(worst > 10f64.to_radians(), "worst error {worst}");
    }

    #[test]
    fn bias_capture_leaves_a_small_residual() {
        let mut m = ImuModel::new(ImuConfig::default(), 1);
        let before = m.bias()[2];
        m.capture_bias();
        assert!((m.bias()[2] - before * 0.05).abs() < 1e-12);
    }
}

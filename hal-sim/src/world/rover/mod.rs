//! Rover kinematics on the flat plane: servos with a finite slew rate, drive speed
//! levels, Ackermann steering about the middle axle, wheel slip, wheel encoders.
//!
//! `RoverWorld::step(dt, &targets)` is a plain copper-rs style step: the servo
//! targets (what the SV203 boards hold) in, the encoder pulses of the step out.
//! The body velocity is the weighted least-squares fit of the six wheel contact
//! constraints (roll along the wheel at its rim speed; no sideways motion), with
//! lateral constraints much stiffer than longitudinal ones, so inconsistent wheel
//! commands make the wheels slip as they would on the real rover. Objects are solid
//! (`contact`): the rover stops against them, its wheels slipping, and each
//! collision is counted.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::world::config::{EncoderConfig, ObstacleObject, RoverGeometry, SlipConfig, World};
use crate::world::truth::{GroundTruth, ObjectTruth, WheelTruth};

mod contact;

use contact::{Contacts, Footprint, Pose, free_share};

/// Neutral servo position.
const NEUTRAL: f64 = 128.0;
/// Weight of a wheel's no-sideways-slip constraint relative to its rolling one.
const LATERAL_WEIGHT: f64 = 100.0;
/// Board index (in `ServoTargets`) of the drive / pan-tilt board and the steering board.
const DRIVE_BOARD: usize = 0;
const STEER_BOARD: usize = 1;
/// Half length and half width of the rover's footprint beyond the wheel centres
/// (wheel radius 44.5 mm ahead and behind, 30 mm of tyre outside the track).
const FOOTPRINT_MARGIN_M: (f64, f64) = (0.0445, 0.03);
/// Steering servo (1-4 on board 2) of each wheel, FL ML RL FR MR RR (devices.md servo map).
const STEER_SERVO: [Option<usize>; 6] = [Some(1), None, Some(2), Some(3), None, Some(4)];

/// Servo positions the boards command: `[board][servo - 1]`, board 0 = the first
/// configured id (drive wheels 1-6, pan 7, tilt 8), board 1 = the second (steering 1-4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoTargets {
    /// Positions 0-255; 0 means no pulses.
    pub positions: [[u8; 8]; 2],
}

impl Default for ServoTargets {
    fn default() -> Self {
        Self {
            positions: [[128; 8]; 2],
        }
    }
}

/// What one step produced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepOutput {
    /// Encoder pulses of each wheel (FL ML RL FR MR RR) in this step; zero for dead encoders.
    pub pulses: [u64; 6],
}

/// The rover's motion now, as the IMU feels it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Kinematics {
    /// Simulated time, seconds.
    pub t_s: f64,
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// Heading, radians, unwrapped.
    pub heading: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub yaw_rate: f64,
    /// Forward speed over the ground, m/s.
    pub speed_mps: f64,
    /// Forward acceleration, m/s^2.
    pub accel_fwd_mps2: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Wheel {
    distance_m: f64,
    rotation_counts: u64,
    delivered: u64,
    rim_speed: f64,
    steer: f64,
}

/// The simulated rover on its plane.
#[derive(Debug, Clone)]
pub struct RoverWorld {
    geom: RoverGeometry,
    slip: SlipConfig,
    enc: EncoderConfig,
    objects: Vec<ObstacleObject>,
    t: f64,
    kin: Kinematics,
    servo: [[f64; 8]; 2],
    wheels: [Wheel; 6],
    slip_state: f64,
    yaw_state: f64,
    rng: ChaCha8Rng,
    contacts: Contacts,
    /// Whether an object cut the last step's motion short.
    blocked: bool,
}

impl RoverWorld {
    /// The rover at its start pose, servos neutral, at time 0.
    pub fn new(world: &World, seed: u64) -> Self {
        let s = world.start;
        Self {
            geom: world.rover,
            slip: world.slip,
            enc: world.encoders.clone(),
            objects: world.objects.clone(),
            t: 0.0,
            kin: Kinematics {
                x: s.x,
                y: s.y,
                heading: s.heading,
                ..Kinematics::default()
            },
            servo: [[NEUTRAL; 8]; 2],
            wheels: [Wheel::default(); 6],
            slip_state: 0.0,
            yaw_state: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            contacts: Contacts::new(world.objects.len()),
            blocked: false,
        }
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.t
    }

    /// The motion now.
    pub fn kinematics(&self) -> Kinematics {
        self.kin
    }

    /// Actual (slewed) position of a servo, `board` 0 or 1, `servo` 1-8.
    pub fn servo_actual(&self, board: usize, servo: usize) -> f64 {
        self.servo[board.min(1)][servo.clamp(1, 8) - 1]
    }

    /// Wheel positions in the rover frame (x forward, y left), FL ML RL FR MR RR.
    pub fn wheel_positions(&self) -> [(f64, f64); 6] {
        let (a, h) = (self.geom.axle_spacing_m, self.geom.track_m / 2.0);
        [(a, h), (0.0, h), (-a, h), (a, -h), (0.0, -h), (-a, -h)]
    }

    /// Rim speed of a drive servo position (devices.md §1 speed levels): |p - 128| at
    /// or below the stop band is stop; above, level = ceil((|p - 128| - band) / step).
    pub fn rim_speed(&self, p: f64) -> f64 {
        let p = p.round();
        let d = (p - NEUTRAL).abs();
        let band = f64::from(self.geom.stop_band);
        if p <= 0.0 || d <= band {
            return 0.0;
        }
        let level = ((d - band) / f64::from(self.geom.counts_per_level))
            .ceil()
            .min(f64::from(self.geom.max_level));
        level * self.geom.speed_per_level_mps * (p - NEUTRAL).signum()
    }

    /// Steering angle of a steering servo position, radians, positive to the left.
    pub fn steer_angle(&self, p: f64) -> f64 {
        ((p.round() - NEUTRAL) / self.geom.steer_counts_per_degree).to_radians()
    }

    /// Advances the world by `dt` seconds with the boards commanding `targets`.
    pub fn step(&mut self, dt: f64, targets: &ServoTargets) -> StepOutput {
        self.slew_servos(dt, targets);
        for (i, w) in self.wheels.iter_mut().enumerate() {
            if let Some(s) = STEER_SERVO[i] {
                w.steer = ((self.servo[STEER_BOARD][s - 1].round() - NEUTRAL)
                    / self.geom.steer_counts_per_degree)
                    .to_radians();
            }
        }
        for i in 0..6 {
            let powered = targets.positions[DRIVE_BOARD][i] != 0;
            self.wheels[i].rim_speed = if powered {
                self.rim_speed(self.servo[DRIVE_BOARD][i])
            } else {
                0.0
            };
        }
        let (vx, vy, w) = self.fit_body_velocity();
        let (vx, vy, w) = self.apply_slip(dt, vx, vy, w);
        // Objects are solid: only the share of the motion before the footprint
        // touches one is travelled; the wheels turn on regardless (they slip).
        let share = self.free_share(dt, vx, vy, w);
        self.blocked = share < 1.0;
        self.integrate(dt, share * vx, share * vy, share * w);
        let (footprint, pose) = (self.footprint(), self.pose());
        self.contacts
            .update(self.objects.iter().map(|o| footprint.gap(pose, o)));
        self.count_encoders(dt)
    }

    /// The rover's footprint: the wheel rectangle plus the tyres around it.
    fn footprint(&self) -> Footprint {
        Footprint {
            half_len: self.geom.axle_spacing_m + FOOTPRINT_MARGIN_M.0,
            half_wid: self.geom.track_m / 2.0 + FOOTPRINT_MARGIN_M.1,
        }
    }

    fn pose(&self) -> Pose {
        Pose {
            x: self.kin.x,
            y: self.kin.y,
            heading: self.kin.heading,
        }
    }

    /// The pose after `dt` at body velocity (`vx`, `vy`, `w`), midpoint heading.
    fn pose_after(&self, dt: f64, vx: f64, vy: f64, w: f64) -> Pose {
        let (s, c) = (self.kin.heading + 0.5 * w * dt).sin_cos();
        Pose {
            x: self.kin.x + (vx * c - vy * s) * dt,
            y: self.kin.y + (vx * s + vy * c) * dt,
            heading: self.kin.heading + w * dt,
        }
    }

    /// The share (0-1) of this step's motion the rover can travel before an object
    /// stops it.
    fn free_share(&self, dt: f64, vx: f64, vy: f64, w: f64) -> f64 {
        if self.objects.is_empty() {
            return 1.0;
        }
        let (footprint, from) = (self.footprint(), self.pose());
        free_share(|k| {
            let to = self.pose_after(dt, k * vx, k * vy, k * w);
            footprint.may_move(from, to, &self.objects)
        })
    }

    fn slew_servos(&mut self, dt: f64, targets: &ServoTargets) {
        let max_move = self.geom.servo_slew_counts_per_s * dt;
        for (actual, target) in self
            .servo
            .iter_mut()
            .flatten()
            .zip(targets.positions.iter().flatten())
        {
            // Position 0 stops the pulses: the servo stays where it is.
            if *target != 0 {
                *actual += (f64::from(*target) - *actual).clamp(-max_move, max_move);
            }
        }
    }

    /// Weighted least squares of the wheel constraints for (vx, vy, yaw rate).
    fn fit_body_velocity(&self) -> (f64, f64, f64) {
        let mut m = [[0.0; 3]; 3];
        let mut b = [0.0; 3];
        for ((x, y), w) in self.wheel_positions().into_iter().zip(&self.wheels) {
            let (s, c) = w.steer.sin_cos();
            // Contact velocity = (vx - w*y, vy + w*x); rolling along (c, s), none along (-s, c).
            let rows = [
                ([c, s, -c * y + s * x], w.rim_speed, 1.0),
                ([-s, c, s * y + c * x], 0.0, LATERAL_WEIGHT),
            ];
            for (row, rhs, weight) in rows {
                for i in 0..3 {
                    for j in 0..3 {
                        m[i][j] += weight * row[i] * row[j];
                    }
                    b[i] += weight * row[i] * rhs;
                }
            }
        }
        let v = solve3(m, b).unwrap_or([0.0; 3]);
        (v[0], v[1], v[2])
    }

    /// Slip: longitudinal loss and yaw skid grow with curvature x track; rough ground
    /// adds correlated random slip and yaw disturbance (thesis §6.4, Fig. 6.20 b).
    fn apply_slip(&mut self, dt: f64, vx: f64, vy: f64, w: f64) -> (f64, f64, f64) {
        let tau = self.slip.correlation_s.max(dt);
        let a = (-dt / tau).exp();
        let k = (1.0 - a * a).sqrt();
        let n1: f64 = StandardNormal.sample(&mut self.rng);
        let n2: f64 = StandardNormal.sample(&mut self.rng);
        self.slip_state = a * self.slip_state + k * n1;
        self.yaw_state = a * self.yaw_state + k * n2;
        let speed = vx.hypot(vy);
        let tightness = if speed > 1e-6 {
            (w / speed).abs() * self.geom.track_m
        } else {
            0.0
        };
        let long = (self.slip.turn_gain * tightness + self.slip.rough_slip * self.slip_state.abs())
            .clamp(0.0, 0.9);
        let yaw_loss = (self.slip.turn_yaw_loss * tightness).clamp(0.0, 0.9);
        let disturbance = self.slip.rough_yaw_per_m * speed * self.yaw_state;
        (
            vx * (1.0 - long),
            vy * (1.0 - long),
            w * (1.0 - yaw_loss) + disturbance,
        )
    }

    fn integrate(&mut self, dt: f64, vx: f64, vy: f64, w: f64) {
        let to = self.pose_after(dt, vx, vy, w);
        (self.kin.x, self.kin.y, self.kin.heading) = (to.x, to.y, to.heading);
        self.kin.accel_fwd_mps2 = if dt > 0.0 {
            (vx - self.kin.speed_mps) / dt
        } else {
            0.0
        };
        self.kin.speed_mps = vx;
        self.kin.yaw_rate = w;
        self.t += dt;
        self.kin.t_s = self.t;
    }

    /// Encoders count wheel rotation (not ground travel), up whatever the direction.
    fn count_encoders(&mut self, dt: f64) -> StepOutput {
        let mut out = StepOutput::default();
        for (i, w) in self.wheels.iter_mut().enumerate() {
            w.distance_m += w.rim_speed.abs() * dt;
            let total = (w.distance_m / self.enc.metres_per_count) as u64;
            let new = total - w.rotation_counts;
            w.rotation_counts = total;
            if !self.enc.dead.contains(&(i as u8 + 1)) {
                out.pulses[i] = new;
                w.delivered += new;
            }
        }
        out
    }

    /// The ground truth now.
    pub fn truth(&self) -> GroundTruth {
        let wheels = self.wheels.map(|w| WheelTruth {
            distance_m: w.distance_m,
            encoder_count: w.delivered,
            rim_speed_mps: w.rim_speed,
            steer_rad: w.steer,
        });
        GroundTruth {
            t_s: self.t,
            x: self.kin.x,
            y: self.kin.y,
            heading: wrap_pi(self.kin.heading),
            heading_unwrapped: self.kin.heading,
            speed_mps: self.kin.speed_mps,
            yaw_rate: self.kin.yaw_rate,
            wheels,
            pan_position: self.servo[DRIVE_BOARD][6],
            tilt_position: self.servo[DRIVE_BOARD][7],
            objects: self
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| ObjectTruth {
                    collisions: self.contacts.of(i),
                    ..ObjectTruth::from(o)
                })
                .collect(),
            touching: self.contacts.touching(),
            collisions: self.contacts.total(),
            blocked: self.blocked,
        }
    }

    /// The objects on the ground.
    pub fn objects(&self) -> &[ObstacleObject] {
        &self.objects
    }
}

/// Wraps an angle to [-pi, pi).
pub(crate) fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Solves a 3x3 linear system by Cramer's rule; `None` if singular.
fn solve3(m: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: &[[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(&m);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = b[i];
        }
        *o = det(&mk) / d;
    }
    Some(out)
}

#[cfg(test)]
mod tests;

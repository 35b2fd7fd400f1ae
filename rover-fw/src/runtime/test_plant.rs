//! A small rover plant for host closed-loop tests: kinematics from the commanded
//! steering and wheel levels, quantised encoders, a noisy reversed-axis gyro, all
//! advanced lazily to the injected clock's time so runs are deterministic.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::clock::{Clock, ManualClock};
use super::hardware::{DriveActuator, DriveCommand, HardwareError, ImuSource, WheelOdometry};
use crate::config::nav::GeometryConfig;
use crate::nav::ackermann::{Ackermann, Curvature, WHEEL_COUNT, Wheel};
use crate::nav::heading::ImuSample;
use crate::nav::pose::Pose;

/// Plant parameters.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    /// Ground speed over rim speed (1.0: no slip).
    pub ground_over_rim: f64,
    /// Gyro noise amplitude, rad/s (uniform).
    pub gyro_noise_rps: f64,
    /// Integration step, seconds.
    pub step_s: f64,
    /// Wheel whose encoder never counts, if any.
    pub stuck_encoder: Option<Wheel>,
    /// Time from a command to the wheels following it (the servo line and the
    /// servos' slew).
    pub command_latency: Duration,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            ground_over_rim: 1.0,
            gyro_noise_rps: 0.0,
            step_s: 0.005,
            stuck_encoder: None,
            command_latency: Duration::ZERO,
        }
    }
}

/// The simulated rover.
pub struct Plant {
    config: PlantConfig,
    ackermann: Ackermann,
    clock: Arc<ManualClock>,
    t: Duration,
    /// True pose.
    pub truth: Pose,
    command: DriveCommand,
    /// Commands on their way to the wheels, with the time they take effect.
    in_flight: std::collections::VecDeque<(Duration, DriveCommand)>,
    counts: [f64; WHEEL_COUNT],
    read_counts: [u64; WHEEL_COUNT],
    yaw_rate: f64,
    noise_state: u64,
    /// Every command applied, with its time.
    pub commands: Vec<(Duration, DriveCommand)>,
}

impl Plant {
    /// A plant at the origin.
    pub fn new(config: PlantConfig, clock: Arc<ManualClock>) -> Arc<Mutex<Plant>> {
        Arc::new(Mutex::new(Plant {
            config,
            ackermann: Ackermann::new(&GeometryConfig::default()),
            clock,
            t: Duration::ZERO,
            truth: Pose::default(),
            command: DriveCommand::STOP,
            in_flight: std::collections::VecDeque::new(),
            counts: [0.0; WHEEL_COUNT],
            read_counts: [0; WHEEL_COUNT],
            yaw_rate: 0.0,
            noise_state: 0x2545_f491_4f6c_dd1d,
            commands: Vec::new(),
        }))
    }

    /// The curvature the front-left wheel's angle implies: tan(d) = kL / (1 - ky).
    fn curvature(&self) -> Curvature {
        let (x, y) = Wheel::FrontLeft.position_m(self.ackermann.geometry());
        let t = self.command.steering_rad[0].tan();
        Curvature(t / (x + y * t))
    }

    /// The true pose now.
    pub fn truth_now(&mut self) -> Pose {
        self.advance();
        self.truth
    }

    fn advance(&mut self) {
        let now = self.clock.now();
        while self.t < now {
            while let Some(&(due, command)) = self.in_flight.front() {
                if due > self.t {
                    break;
                }
                self.command = command;
                self.in_flight.pop_front();
            }
            let curvature = self.curvature();
            let ratios = self.ackermann.travel_ratios(curvature);
            let dt = self.config.step_s.min((now - self.t).as_secs_f64());
            let rims: [f64; WHEEL_COUNT] =
                std::array::from_fn(|i| f64::from(self.command.wheel_levels[i].get()) * 0.02);
            let centre =
                (0..WHEEL_COUNT).map(|i| rims[i] / ratios[i]).sum::<f64>() / WHEEL_COUNT as f64;
            let v = centre * self.config.ground_over_rim;
            self.yaw_rate = v * curvature.0;
            let mid = self.truth.heading + self.yaw_rate * dt / 2.0;
            self.truth.x += v * dt * mid.cos();
            self.truth.y += v * dt * mid.sin();
            self.truth.heading += self.yaw_rate * dt;
            for (i, count) in self.counts.iter_mut().enumerate() {
                if Some(Wheel::ALL[i]) != self.config.stuck_encoder {
                    *count += (rims[i] * dt).abs() / 0.001_866;
                }
            }
            self.t += Duration::from_secs_f64(dt);
        }
    }

    fn noise(&mut self) -> f64 {
        // xorshift64: deterministic noise without a dependency.
        self.noise_state ^= self.noise_state << 13;
        self.noise_state ^= self.noise_state >> 7;
        self.noise_state ^= self.noise_state << 17;
        (self.noise_state as f64 / u64::MAX as f64 * 2.0 - 1.0) * self.config.gyro_noise_rps
    }
}

fn lock(plant: &Mutex<Plant>) -> std::sync::MutexGuard<'_, Plant> {
    plant
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Fake IMU reading the plant (reversed yaw axis, like ours).
pub struct PlantImu(pub Arc<Mutex<Plant>>);

impl ImuSource for PlantImu {
    fn read(&mut self) -> Result<ImuSample, HardwareError> {
        let mut plant = lock(&self.0);
        plant.advance();
        let rate = -(plant.yaw_rate + plant.noise());
        Ok(ImuSample {
            yaw_rate_rps: rate,
            stabilised_yaw_rad: Some(-plant.truth.heading),
        })
    }
}

/// Fake counter board reading the plant's whole encoder counts.
pub struct PlantOdometry(pub Arc<Mutex<Plant>>);

impl WheelOdometry for PlantOdometry {
    fn read_travel(&mut self) -> Result<[Option<f64>; WHEEL_COUNT], HardwareError> {
        let mut plant = lock(&self.0);
        plant.advance();
        let mut travel = [None; WHEEL_COUNT];
        for (i, slot) in travel.iter_mut().enumerate() {
            let whole = plant.counts[i].floor() as u64;
            *slot = Some((whole - plant.read_counts[i]) as f64 * 0.001_866);
            plant.read_counts[i] = whole;
        }
        Ok(travel)
    }
}

/// Fake servo boards driving the plant.
pub struct PlantActuator(pub Arc<Mutex<Plant>>);

impl DriveActuator for PlantActuator {
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
        let mut plant = lock(&self.0);
        plant.advance();
        let t = plant.t;
        if plant.config.command_latency.is_zero() {
            plant.command = *command;
        } else {
            let due = t + plant.config.command_latency;
            plant.in_flight.push_back((due, *command));
        }
        plant.commands.push((t, *command));
        Ok(())
    }

    fn stop_all(&mut self) -> Result<(), HardwareError> {
        self.apply(&DriveCommand::STOP)
    }
}

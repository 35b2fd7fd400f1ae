//! Runs the rover's navigation stack against hal-sim's world model in process, on a
//! simulated clock: the simulator's kinematics, slip, encoders and IMU model, with
//! the drivers' servo calibration in between, but no ptys and no serial timing
//! (a fixed command latency stands in for the SV203 line). Faster than real time,
//! so whole paths and many seeds fit in a test or a benchmark.
//!
//! Shared by the `nav_world` integration tests and the `nav_bench` benchmark.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use hal_sim::{ImuModel, RoverWorld, ServoTargets, World};
use rover_fw::config::NavConfig;
use rover_fw::drivers::sv203::{DriveCalibration, SpeedLevel, SteeringAngle, SteeringCalibration};
use rover_fw::nav::heading::ImuSample;
use rover_fw::nav::{Point, Pose};
use rover_fw::runtime::clock::{Clock, ManualClock};
use rover_fw::runtime::drive_path::{DriveOutcome, RunMode, drive_path};
use rover_fw::runtime::hardware::{
    DriveActuator, DriveCommand, HardwareError, ImuSource, WheelOdometry,
};

/// World integration step, seconds (hal-sim integrates at 200 Hz).
const WORLD_STEP_S: f64 = 0.005;
/// Time for the SV203 line to carry a full command (ten servos at 9600 baud).
pub const COMMAND_LATENCY: Duration = Duration::from_millis(60);
/// Truth is sampled this often for the path metrics.
const TRUTH_SAMPLE_S: f64 = 0.05;

/// Simulated time each hardware call holds the loop that makes it: the call
/// advances the simulated clock, so a loop body takes time and can overrun.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HardwareCosts {
    /// One IMU poll.
    pub imu_read: Duration,
    /// One read of the six wheel counters.
    pub odometry_read: Duration,
    /// Handing one drive command to the servo line.
    pub actuator_apply: Duration,
}

impl HardwareCosts {
    /// Hardware that answers at once (the clock moves only when a loop sleeps).
    pub const NONE: HardwareCosts = HardwareCosts {
        imu_read: Duration::ZERO,
        odometry_read: Duration::ZERO,
        actuator_apply: Duration::ZERO,
    };

    /// The lines' own times: a 3DM-GX1 0x31 poll at 115200 baud is 1 byte out
    /// and 23 back (2.1 ms); the counter board's save and twelve hold-register
    /// reads are port I/O (0.1 ms); a drive command is written to the serial
    /// driver's buffer (0.5 ms), while the SV203 line's own 60 ms is
    /// [`COMMAND_LATENCY`], which the control loop does not wait for.
    pub const LINES: HardwareCosts = HardwareCosts {
        imu_read: Duration::from_micros(2_100),
        odometry_read: Duration::from_micros(100),
        actuator_apply: Duration::from_micros(500),
    };
}

/// The simulated rover and what was recorded while it drove.
pub struct SimRover {
    world: RoverWorld,
    imu: ImuModel,
    clock: Arc<ManualClock>,
    costs: HardwareCosts,
    t_s: f64,
    targets: ServoTargets,
    pending: VecDeque<(f64, ServoTargets)>,
    pulses: [u64; 6],
    metres_per_count: f64,
    next_sample_s: f64,
    /// True (x, y, speed) every 50 ms.
    pub truth_track: Vec<(f64, f64, f64)>,
    /// Commanded wheel levels with their time, seconds.
    pub level_log: Vec<(f64, [i8; 6])>,
}

impl SimRover {
    fn new(world: &World, seed: u64, clock: Arc<ManualClock>, costs: HardwareCosts) -> Self {
        let mut imu = ImuModel::new(world.imu, seed);
        // The drive command captures the IMU's own bias first (3DM-GX1 0x06).
        imu.capture_bias();
        Self {
            world: RoverWorld::new(world, seed),
            imu,
            clock,
            costs,
            t_s: 0.0,
            targets: ServoTargets::default(),
            pending: VecDeque::new(),
            pulses: [0; 6],
            metres_per_count: world.encoders.metres_per_count,
            next_sample_s: 0.0,
            truth_track: Vec::new(),
            level_log: Vec::new(),
        }
    }

    /// The hardware call takes `cost` of simulated time, then the world catches up.
    fn spend(&mut self, cost: Duration) {
        self.clock.advance(cost);
        self.advance();
    }

    fn advance(&mut self) {
        let now = self.clock.now().as_secs_f64();
        while self.t_s + WORLD_STEP_S <= now + 1e-12 {
            while self
                .pending
                .front()
                .is_some_and(|(due, _)| *due <= self.t_s)
            {
                if let Some((_, targets)) = self.pending.pop_front() {
                    self.targets = targets;
                }
            }
            let out = self.world.step(WORLD_STEP_S, &self.targets);
            for (total, new) in self.pulses.iter_mut().zip(out.pulses) {
                *total += new;
            }
            self.t_s += WORLD_STEP_S;
            if self.t_s >= self.next_sample_s {
                let k = self.world.kinematics();
                self.truth_track.push((k.x, k.y, k.speed_mps));
                self.next_sample_s += TRUTH_SAMPLE_S;
            }
        }
    }

    /// The true pose now.
    pub fn truth(&self) -> Pose {
        let t = self.world.truth();
        Pose {
            x: t.x,
            y: t.y,
            heading: t.heading_unwrapped,
        }
    }
}

fn lock(rover: &Mutex<SimRover>) -> MutexGuard<'_, SimRover> {
    rover
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

struct WorldImu(Arc<Mutex<SimRover>>);

impl ImuSource for WorldImu {
    fn read(&mut self) -> Result<ImuSample, HardwareError> {
        let mut rover = lock(&self.0);
        let cost = rover.costs.imu_read;
        rover.spend(cost);
        let kinematics = rover.world.kinematics();
        let reading = rover.imu.reading(&kinematics);
        Ok(ImuSample {
            yaw_rate_rps: reading.rate_rad_s[2],
            stabilised_yaw_rad: Some(reading.stab_euler_deg[2].to_radians()),
        })
    }
}

struct WorldOdometry {
    rover: Arc<Mutex<SimRover>>,
    last: [u64; 6],
}

impl WheelOdometry for WorldOdometry {
    fn read_travel(&mut self) -> Result<[Option<f64>; 6], HardwareError> {
        let mut rover = lock(&self.rover);
        let cost = rover.costs.odometry_read;
        rover.spend(cost);
        let metres = rover.metres_per_count;
        let travel =
            std::array::from_fn(|i| Some((rover.pulses[i] - self.last[i]) as f64 * metres));
        self.last = rover.pulses;
        Ok(travel)
    }
}

struct WorldActuator {
    rover: Arc<Mutex<SimRover>>,
    drive: DriveCalibration,
    steering: SteeringCalibration,
}

impl DriveActuator for WorldActuator {
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
        let mut targets = ServoTargets::default();
        for (slot, &level) in targets.positions[0].iter_mut().zip(&command.wheel_levels) {
            *slot = self.drive.position(level).0;
        }
        for (slot, &angle) in targets.positions[1].iter_mut().zip(&command.steering_rad) {
            *slot = self.steering.position(SteeringAngle(angle)).0;
        }
        let mut rover = lock(&self.rover);
        let cost = rover.costs.actuator_apply;
        rover.spend(cost);
        let due = rover.t_s + COMMAND_LATENCY.as_secs_f64();
        let t = rover.t_s;
        rover
            .level_log
            .push((t, command.wheel_levels.map(SpeedLevel::get)));
        rover.pending.push_back((due, targets));
        Ok(())
    }

    fn stop_all(&mut self) -> Result<(), HardwareError> {
        self.apply(&DriveCommand::STOP)
    }
}

/// A finished run.
pub struct WorldRun {
    /// What the stack reported.
    pub outcome: DriveOutcome,
    /// The true final pose.
    pub truth: Pose,
    /// The simulated rover with its recordings.
    pub rover: Arc<Mutex<SimRover>>,
}

impl WorldRun {
    /// Believed-vs-true final position error, metres.
    pub fn position_error_m(&self) -> f64 {
        self.outcome
            .believed
            .position()
            .distance_to(self.truth.position())
    }

    /// Believed-vs-true final heading error, radians (wrapped).
    pub fn heading_error_rad(&self) -> f64 {
        rover_fw::nav::heading::wrap_angle(self.outcome.believed.heading - self.truth.heading).abs()
    }

    /// True distance travelled, metres.
    pub fn travelled_m(&self) -> f64 {
        let rover = lock(&self.rover);
        rover
            .truth_track
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .sum()
    }

    /// RMS error of the true speed's one-second running mean against `target_mps`,
    /// over the samples from `from_s` to `until_s` of the run.
    pub fn speed_rms_error(&self, target_mps: f64, from_s: f64, until_s: f64) -> f64 {
        let rover = lock(&self.rover);
        let per_second = (1.0 / TRUTH_SAMPLE_S).round() as usize;
        let first = (from_s / TRUTH_SAMPLE_S) as usize;
        let last = ((until_s / TRUTH_SAMPLE_S) as usize).min(rover.truth_track.len());
        let speeds: Vec<f64> = rover.truth_track[first.min(last)..last]
            .iter()
            .map(|s| s.2)
            .collect();
        let errors: Vec<f64> = speeds
            .windows(per_second)
            .map(|w| w.iter().sum::<f64>() / w.len() as f64 - target_mps)
            .collect();
        (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt()
    }

    /// RMS distance of the true track from the polyline origin -> goals, metres.
    pub fn cross_track_rms_m(&self, goals: &[Point]) -> f64 {
        let mut path = vec![Point::default()];
        path.extend_from_slice(goals);
        let rover = lock(&self.rover);
        let squares: Vec<f64> = rover
            .truth_track
            .iter()
            .map(|&(x, y, _)| distance_to_polyline(Point::new(x, y), &path).powi(2))
            .collect();
        (squares.iter().sum::<f64>() / squares.len().max(1) as f64).sqrt()
    }
}

fn distance_to_polyline(p: Point, path: &[Point]) -> f64 {
    path.windows(2)
        .map(|seg| {
            let (a, b) = (seg[0], seg[1]);
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((p.x - a.x) * dx + (p.y - a.y) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            p.distance_to(Point::new(a.x + t * dx, a.y + t * dy))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Drives `goals` with `seed` in hal-sim's built-in world (default slip, gyro and
/// encoders) with a clear floor: its cups and ball are solid, and this stack
/// drives without the camera, so a path's turn could end against one.
pub fn drive_in_world(config: &NavConfig, goals: &[Point], seed: u64) -> WorldRun {
    drive_in(&World::empty(), config, goals, seed)
}

/// Drives `goals` in `world` with `seed`, the hardware answering at once.
pub fn drive_in(world: &World, config: &NavConfig, goals: &[Point], seed: u64) -> WorldRun {
    drive_with_costs(world, config, goals, seed, HardwareCosts::NONE)
}

/// Drives `goals` in `world` with `seed`, each hardware call taking its `costs`.
pub fn drive_with_costs(
    world: &World,
    config: &NavConfig,
    goals: &[Point],
    seed: u64,
    costs: HardwareCosts,
) -> WorldRun {
    let clock = Arc::new(ManualClock::new());
    let rover = Arc::new(Mutex::new(SimRover::new(
        world,
        seed,
        Arc::clone(&clock),
        costs,
    )));
    let imu = WorldImu(Arc::clone(&rover));
    let odometry = WorldOdometry {
        rover: Arc::clone(&rover),
        last: [0; 6],
    };
    let actuator = WorldActuator {
        rover: Arc::clone(&rover),
        drive: DriveCalibration::default(),
        steering: SteeringCalibration::default(),
    };
    let outcome = drive_path(
        config,
        imu,
        odometry,
        actuator,
        goals,
        clock,
        RunMode::Lockstep,
    );
    let outcome = match outcome {
        Ok(outcome) => outcome,
        Err(err) => panic!("drive could not start: {err}"),
    };
    let truth = lock(&rover).truth();
    WorldRun {
        outcome,
        truth,
        rover,
    }
}

/// The 2 m x 2 m square, counter-clockwise, back to the start.
pub fn square() -> Vec<Point> {
    vec![
        Point::new(2.0, 0.0),
        Point::new(2.0, 2.0),
        Point::new(0.0, 2.0),
        Point::new(0.0, 0.0),
    ]
}

/// Out 2 m and straight back: a 180-degree turn at the far end.
pub fn out_and_back() -> Vec<Point> {
    vec![Point::new(2.0, 0.0), Point::new(0.0, 0.0)]
}

/// 2 m ahead, then a left turn and 1.5 m more: an open path, whose end shows an
/// odometry scale error that a closed path cancels (its believed and true paths
/// are the same shape at different sizes, both ending at the start).
pub fn open_l() -> Vec<Point> {
    vec![Point::new(2.0, 0.0), Point::new(2.0, 1.5)]
}

//! hal-sim's world file (`hal_sim::World`).
//!
//! A world that loads must pass its own validation and simulate: the rover driven
//! forward, steered and reversed for two simulated seconds at the configured step
//! rate keeps a finite ground truth, and the IMU model gives finite readings.

use hal_sim::{GroundTruth, ImuModel, ImuReading, RoverWorld, ServoTargets, World};

/// Simulated seconds per input.
const RUN_S: f64 = 2.0;
/// Steps at most, whatever the step rate (a world may ask for kHz).
const MAX_STEPS: usize = 4_000;

/// Arbitrary bytes as a world file.
pub fn world(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(world) = World::from_toml_str(text) else {
        return;
    };
    if let Err(e) = world.validate() {
        panic!("a loaded world fails its own validation: {e}");
    }
    let dt = 1.0 / world.physics.step_hz;
    assert!(
        dt.is_finite() && dt > 0.0,
        "step rate {}",
        world.physics.step_hz
    );
    let steps = ((RUN_S / dt) as usize).clamp(1, MAX_STEPS);
    let mut rover = RoverWorld::new(&world, 7);
    let mut imu = ImuModel::new(world.imu, 7);
    for i in 0..steps {
        rover.step(dt, &targets(i * 4 / steps));
        if i % 16 == 0 {
            check_reading(&imu.reading(&rover.kinematics()));
        }
    }
    check_truth(&rover.truth());
}

/// Neutral, full ahead, full ahead steered hard, full astern: the four quarters.
fn targets(quarter: usize) -> ServoTargets {
    let mut t = ServoTargets::default();
    let (drive, steer) = match quarter {
        0 => (128, 128),
        1 => (255, 128),
        2 => (255, 40),
        _ => (1, 200),
    };
    for board in &mut t.positions {
        board[..3].fill(drive);
        board[3..6].fill(steer);
    }
    t
}

fn check_truth(t: &GroundTruth) {
    let mut values = vec![t.t_s, t.x, t.y, t.heading, t.speed_mps, t.yaw_rate];
    for w in &t.wheels {
        values.extend([w.distance_m, w.rim_speed_mps, w.steer_rad]);
    }
    assert!(values.iter().all(|v| v.is_finite()), "ground truth {t:?}");
}

fn check_reading(r: &ImuReading) {
    let finite = [
        r.mag_gauss,
        r.accel_g,
        r.rate_rad_s,
        r.stab_mag_gauss,
        r.stab_accel_g,
        r.stab_euler_deg,
        r.inst_euler_deg,
    ]
    .iter()
    .flatten()
    .chain([&r.temperature_c])
    .all(|v| v.is_finite());
    assert!(finite, "IMU reading {r:?}");
}

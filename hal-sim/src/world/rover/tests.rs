use super::*;
use crate::world::config::{ImuConfig, ObjectKind};
use crate::world::imu::ImuModel;

const DT: f64 = 1.0 / 200.0;

fn ideal_world() -> World {
    World {
        slip: SlipConfig::none(),
        ..World::empty()
    }
}

fn run(rover: &mut RoverWorld, targets: &ServoTargets, seconds: f64) -> [u64; 6] {
    let mut pulses = [0u64; 6];
    for _ in 0..(seconds / DT).round() as usize {
        let out = rover.step(DT, targets);
        for (p, n) in pulses.iter_mut().zip(out.pulses) {
            *p += n;
        }
    }
    pulses
}

/// The drive position giving speed level `level` forward: the middle of its band.
fn drive_position(level: u8) -> u8 {
    128 + 10 + 4 * level - 2
}

#[test]
fn straight_drive_at_each_speed_level_covers_level_times_2_cm_per_second() {
    for level in 1..=10u8 {
        let mut rover = RoverWorld::new(&ideal_world(), 1);
        let mut t = ServoTargets::default();
        t.positions[0][..6].fill(drive_position(level));
        run(&mut rover, &t, 1.0);
        let (x0, d0) = (rover.truth().x, rover.truth().wheels[0].distance_m);
        let pulses = run(&mut rover, &t, 10.0);
        let truth = rover.truth();
        let expected = f64::from(level) * 0.02 * 10.0;
        assert!(
            (truth.x - x0 - expected).abs() < 1e-9,
            "level {level}: {} m",
            truth.x - x0
        );
        assert!(truth.y.abs() < 1e-9 && truth.heading.abs() < 1e-9);
        let rolled = truth.wheels[0].distance_m - d0;
        let counts = (expected / 0.001866).floor();
        assert!(
            (pulses[0] as f64 - counts).abs() <= 1.0,
            "level {level}: {} pulses, {counts} expected",
            pulses[0]
        );
        assert!((rolled - expected).abs() < 1e-9);
    }
}

#[test]
fn reverse_drive_moves_backwards_and_encoders_still_count_up() {
    let mut rover = RoverWorld::new(&ideal_world(), 1);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(128 - 10 - 4 * 4 + 2);
    let pulses = run(&mut rover, &t, 5.0);
    assert!(rover.truth().x < -0.35);
    assert!(pulses.iter().all(|p| *p > 180));
}

const MAPPING_VECTORS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../spec/vectors/drive_mapping.json"
);

fn mapping_vectors() -> serde_json::Value {
    let text = std::fs::read_to_string(MAPPING_VECTORS)
        .unwrap_or_else(|e| panic!("cannot read {MAPPING_VECTORS}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{MAPPING_VECTORS} is not JSON: {e}"))
}

#[test]
fn every_drive_position_turns_the_wheel_at_the_rim_speed_of_its_vector_row() {
    let rover = RoverWorld::new(&ideal_world(), 1);
    let json = mapping_vectors();
    let rows = json["drive"].as_array().expect("a drive array");
    assert_eq!(rows.len(), 256);
    for (i, row) in rows.iter().enumerate() {
        let p = row["p"].as_f64().expect("p");
        assert_eq!(p, i as f64, "rows are in position order");
        if p == 0.0 {
            // M0 switches the pulses off (devices.md §1); the vectors' p = 0 row
            // extends the speed formula to it. The wheel stops: checked below.
            continue;
        }
        let level = row["level"].as_f64().expect("level");
        let direction = row["direction"].as_f64().expect("direction");
        let expected = row["rim_speed_mps"].as_f64().expect("rim_speed_mps");
        assert!((level * 0.02 * direction - expected).abs() < 1e-12, "{row}");
        assert!(
            (rover.rim_speed(p) - expected).abs() < 1e-12,
            "p = {p}: {} m/s, the vectors say {expected}",
            rover.rim_speed(p)
        );
    }
}

#[test]
fn m0_switches_a_drive_servos_pulses_off_and_its_wheel_stops() {
    let mut rover = RoverWorld::new(&ideal_world(), 1);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(5));
    run(&mut rover, &t, 2.0);
    assert!(rover.truth().speed_mps > 0.09, "{:?}", rover.truth());
    t.positions[0][..6].fill(0);
    run(&mut rover, &t, 0.1);
    let x = rover.truth().x;
    run(&mut rover, &t, 2.0);
    assert_eq!(rover.truth().x, x);
    assert_eq!(rover.truth().speed_mps, 0.0);
}

#[test]
fn every_steering_position_of_the_vectors_steers_to_its_angle() {
    let rover = RoverWorld::new(&ideal_world(), 1);
    let json = mapping_vectors();
    let rows = json["steering"].as_array().expect("a steering array");
    assert!(rows.len() >= 10, "{} steering rows", rows.len());
    for row in rows {
        let p = row["p"].as_f64().expect("p");
        let expected = row["angle_of_p_deg"].as_f64().expect("angle_of_p_deg");
        let angle = rover.steer_angle(p).to_degrees();
        // The vectors give six decimals.
        assert!(
            (angle - expected).abs() < 1e-6,
            "p = {p}: {angle} degrees, the vectors say {expected}"
        );
        // The row's angle is what a driver asked for: p is its nearest count.
        let asked = row["angle_deg"].as_f64().expect("angle_deg");
        assert!((angle - asked).abs() <= 0.5 / 1.411 + 1e-9, "{row}");
    }
}

#[test]
fn servos_slew_at_the_configured_rate() {
    let mut rover = RoverWorld::new(&ideal_world(), 1);
    let mut t = ServoTargets::default();
    t.positions[0][6] = 228;
    run(&mut rover, &t, 0.1);
    assert!(
        (rover.servo_actual(0, 7) - 168.0).abs() < 1e-9,
        "{}",
        rover.servo_actual(0, 7)
    );
    run(&mut rover, &t, 0.5);
    assert_eq!(rover.servo_actual(0, 7), 228.0);
}

/// Steering positions (FL, RL, FR, RR) for a left turn of radius `r` about a centre on
/// the middle axle's line: tan(delta) = axle spacing / (r -+ half track).
fn ackermann_positions(r: f64) -> [u8; 4] {
    let deg = |y: f64, x: f64| (x / (r - y)).atan().to_degrees();
    let p = |d: f64| (128.0 + d * 1.411).round() as u8;
    [
        p(deg(0.15, 0.18)),
        p(deg(0.15, -0.18)),
        p(deg(-0.15, 0.18)),
        p(deg(-0.15, -0.18)),
    ]
}

#[test]
fn ackermann_steering_turns_about_the_commanded_radius() {
    for r in [0.45, 1.0, 2.0, 4.0] {
        let mut rover = RoverWorld::new(&ideal_world(), 1);
        let mut t = ServoTargets::default();
        t.positions[0][..6].fill(drive_position(4));
        t.positions[1][..4].copy_from_slice(&ackermann_positions(r));
        run(&mut rover, &t, 2.0);
        let truth = rover.truth();
        let measured = truth.speed_mps / truth.yaw_rate;
        // Servo positions are whole counts (0.71 degree steps): each steered wheel's
        // quantised angle puts its centre at y + x / tan(delta); the rover turns within
        // the spread of those centres.
        let implied: Vec<f64> = [(0.18, 0.15), (-0.18, 0.15), (0.18, -0.15), (-0.18, -0.15)]
            .iter()
            .zip(ackermann_positions(r))
            .map(|((x, y), p)| y + x / ((f64::from(p) - 128.0) / 1.411).to_radians().tan())
            .collect();
        let (lo, hi) = implied
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)));
        assert!(
            measured > lo * 0.99 && measured < hi * 1.01,
            "radius {r}: measured {measured}, wheels imply {implied:?}"
        );
        assert!(
            (measured - r).abs() / r < 0.1,
            "radius {r}: measured {measured}"
        );
    }
}

#[test]
fn a_right_turn_has_a_negative_yaw_rate() {
    let mut rover = RoverWorld::new(&ideal_world(), 1);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(3));
    let left = ackermann_positions(1.0);
    // Mirror: right-turn angles are the negated left-turn ones with sides swapped.
    let mirror = |p: u8| 256 - u16::from(p);
    t.positions[1][..4].copy_from_slice(&[
        mirror(left[2]) as u8,
        mirror(left[3]) as u8,
        mirror(left[0]) as u8,
        mirror(left[1]) as u8,
    ]);
    run(&mut rover, &t, 2.0);
    assert!(rover.truth().yaw_rate < -0.05);
}

#[test]
fn dead_encoders_deliver_no_pulses_but_their_wheel_still_turns() {
    let world = World {
        encoders: EncoderConfig {
            dead: vec![2, 4, 6],
            ..EncoderConfig::default()
        },
        ..ideal_world()
    };
    let mut rover = RoverWorld::new(&world, 21);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(4));
    let pulses = run(&mut rover, &t, 5.0);
    assert_eq!([pulses[1], pulses[3], pulses[5]], [0, 0, 0]);
    assert!(pulses[0] > 200 && pulses[2] > 200 && pulses[4] > 200);
    assert!(rover.truth().wheels[1].distance_m > 0.39);
}

/// Heading from the integrated gyro rate minus the true heading change, after 20 s
/// of a steady turn, and the true change.
fn integrated_gyro_error(cfg: ImuConfig, seed: u64) -> (f64, f64) {
    let mut rover = RoverWorld::new(&World::empty(), seed);
    let mut imu = ImuModel::new(cfg, seed);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(4));
    t.positions[1][..4].copy_from_slice(&ackermann_positions(0.6));
    let mut integrated = 0.0;
    for _ in 0..GYRO_TEST_STEPS {
        rover.step(DT, &t);
        // yaw_sign = -1: the IMU reports minus the rover's yaw rate.
        integrated -= imu.reading(&rover.kinematics()).rate_rad_s[2] * DT;
    }
    let truth = rover.truth().heading_unwrapped;
    (integrated - truth, truth)
}

/// 20 s at 200 Hz.
const GYRO_TEST_STEPS: usize = 20 * 200;

#[test]
fn gyro_rate_integrates_to_the_true_heading_change_within_the_noise() {
    // No bias and no bias walk: only the white noise is left, whose integral has a
    // closed-form spread. (The default walk, 0.0002 rad/s per root second, alone
    // drifts ~0.01 rad over 20 s, twice this bound.)
    let cfg = ImuConfig {
        gyro_bias_rad_s: [0.0; 3],
        gyro_bias_walk: 0.0,
        ..ImuConfig::default()
    };
    // White noise 0.003 rad/s per sample at 200 Hz over 20 s: sigma ~ 0.003 * DT * sqrt(4000).
    let sigma = cfg.gyro_noise_rad_s * DT * (GYRO_TEST_STEPS as f64).sqrt();
    for seed in [7, 8, 19, 42, 1234, 99_999] {
        let (error, truth) = integrated_gyro_error(cfg, seed);
        assert!(truth > 2.0, "seed {seed}: turned {truth} rad");
        assert!(
            error.abs() < 5.0 * sigma,
            "seed {seed}: integrated heading off by {error} rad, 5 sigma is {}",
            5.0 * sigma
        );
    }
}

#[test]
fn slip_in_tight_turns_makes_encoder_distance_exceed_ground_distance() {
    let mut rover = RoverWorld::new(&World::empty(), 3);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(4));
    t.positions[1][..4].copy_from_slice(&ackermann_positions(0.45));
    let mut ground = 0.0;
    for _ in 0..(30 * 200) {
        rover.step(DT, &t);
        ground += rover.kinematics().speed_mps.abs() * DT;
    }
    let rolled = rover.truth().wheels[1].distance_m;
    assert!(
        ground < 0.97 * rolled,
        "ground {ground} m, rolled {rolled} m"
    );
}

#[test]
fn same_seed_gives_the_same_trajectory() {
    let traj = |seed| {
        let mut rover = RoverWorld::new(&World::empty(), seed);
        let mut t = ServoTargets::default();
        t.positions[0][..6].fill(drive_position(4));
        t.positions[1][..4].copy_from_slice(&ackermann_positions(1.0));
        run(&mut rover, &t, 5.0);
        (rover.truth().x, rover.truth().y)
    };
    assert_eq!(traj(5), traj(5));
    assert_ne!(traj(5), traj(6));
}

/// Largest believed-vs-true error of the U-turn dead reckoning below, metres.
const DEAD_RECKONING_ERROR_M: f64 = 0.55;

/// Largest error of the same dead reckoning at the end of its first, straight leg.
const FIRST_LEG_ERROR_M: f64 = 0.10;

#[test]
fn dead_reckoning_from_encoders_and_gyro_drifts_after_u_turns() {
    // Indoors-style dead reckoning (thesis §6.3): heading from the integrated gyro,
    // distance from the mean of the live encoders, on the default (slipping) ground.
    let world = World {
        encoders: EncoderConfig {
            dead: vec![2, 4, 6],
            ..EncoderConfig::default()
        },
        ..World::empty()
    };
    let mut rover = RoverWorld::new(&world, 21);
    let mut imu = ImuModel::new(ImuConfig::default(), 21);
    imu.capture_bias();
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(4));
    // Straight 40 s, a tight U-turn, straight back, and another U-turn: about 9 m.
    let legs = [
        (None, 40.0),
        (Some(0.45), 17.7),
        (None, 40.0),
        (Some(0.45), 17.7),
    ];
    let mut first_leg_error = None;
    for (radius, seconds) in legs {
        t.positions[1][..4].copy_from_slice(&radius.map_or([128; 4], ackermann_positions));
        for _ in 0..(seconds / DT) as usize {
            let out = rover.step(DT, &t);
            heading -= imu.reading(&rover.kinematics()).rate_rad_s[2] * DT;
            let d = (out.pulses[0] + out.pulses[2] + out.pulses[4]) as f64 / 3.0 * 0.001866;
            x += d * heading.cos();
            y += d * heading.sin();
        }
        let truth = rover.truth();
        first_leg_error.get_or_insert((x - truth.x).hypot(y - truth.y));
    }
    // The out-and-back path cancels a scale error of the odometry (both paths
    // end near the start); the first, open leg shows it. This seed is 0.050 m off
    // after those 3.15 m; the bound is twice that. A 5 % scale error gives 0.21 m.
    let first_leg_error = first_leg_error.unwrap_or(f64::INFINITY);
    assert!(
        first_leg_error < FIRST_LEG_ERROR_M,
        "dead reckoning {first_leg_error} m off after the first leg, more than twice the 0.050 m \
         this seed gives"
    );
    let truth = rover.truth();
    let error = (x - truth.x).hypot(y - truth.y);
    assert!(
        error > 0.05,
        "dead reckoning is too good to be true: {error} m"
    );
    // This seed gives 0.36 m; the bound is 1.5 times that. A gyro whose bias
    // walks five times faster (0.001 rad/s per root second) gives 1.3 m.
    assert!(
        error < DEAD_RECKONING_ERROR_M,
        "dead reckoning error {error} m, more than 1.5 times the 0.36 m this seed gives"
    );
}

/// A world with one `kind` object of radius `radius_m` at (1, `y`).
fn one_object(
    world: World,
    kind: crate::world::config::ObjectKind,
    y: f64,
    radius_m: f64,
) -> World {
    World {
        objects: vec![crate::world::config::ObstacleObject {
            kind,
            x: 1.0,
            y,
            radius_m,
            height_m: 0.11,
            color: [200, 20, 25],
        }],
        ..world
    }
}

/// Half the footprint's length: axle spacing plus a wheel radius.
const HALF_LENGTH_M: f64 = 0.18 + 0.0445;

#[test]
fn driving_straight_into_an_object_stops_the_rover_at_its_face_and_counts_one_collision() {
    use crate::world::config::ObjectKind;
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(5));
    for (kind, radius) in [(ObjectKind::Cup, 0.045), (ObjectKind::Ball, 0.1)] {
        let mut rover = RoverWorld::new(&one_object(ideal_world(), kind, 0.0, radius), 1);
        // 0.1 m/s for 15 s would carry the rover 1.5 m, through the object.
        run(&mut rover, &t, 15.0);
        let truth = rover.truth();
        let face = 1.0 - radius - HALF_LENGTH_M;
        assert!(
            (truth.x - face).abs() < 1e-4 && truth.y.abs() < 1e-9,
            "{kind:?}: stopped at x = {}, the face is at {face}",
            truth.x
        );
        assert_eq!(
            (
                truth.collisions,
                truth.objects[0].collisions,
                truth.touching.clone()
            ),
            (1, 1, vec![0]),
            "{kind:?}"
        );
        assert!(truth.blocked && truth.speed_mps.abs() < 1e-6, "{truth:?}");
        // The wheels kept turning: they rolled 1.5 m of rim for the ground travelled.
        assert!(truth.wheels[0].distance_m > 1.49, "{truth:?}");
    }
}

#[test]
fn driving_past_an_object_counts_no_collision() {
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(5));
    // 0.18 m half width + 0.045 m cup radius: a cup 0.3 m aside is missed.
    let world = one_object(ideal_world(), ObjectKind::Cup, 0.3, 0.045);
    let mut rover = RoverWorld::new(&world, 1);
    run(&mut rover, &t, 15.0);
    let truth = rover.truth();
    assert!(truth.x > 1.45, "the rover was held up at {}", truth.x);
    assert_eq!((truth.collisions, truth.touching.len()), (0, 0));
    assert!(!truth.blocked);
}

#[test]
fn pressing_on_rough_ground_is_one_collision_and_backing_off_and_returning_is_another() {
    // Rough ground (the default slip): the speed jitters while the rover pushes.
    let world = one_object(World::empty(), ObjectKind::Cup, 0.0, 0.045);
    let mut rover = RoverWorld::new(&world, 3);
    let (mut forward, mut back) = (ServoTargets::default(), ServoTargets::default());
    forward.positions[0][..6].fill(drive_position(5));
    back.positions[0][..6].fill(128 - (drive_position(5) - 128));
    run(&mut rover, &forward, 15.0);
    assert_eq!(rover.truth().collisions, 1);
    run(&mut rover, &back, 2.0);
    let truth = rover.truth();
    assert!(
        truth.touching.is_empty() && truth.x < 1.0 - 0.045 - HALF_LENGTH_M - 0.1,
        "{truth:?}"
    );
    run(&mut rover, &forward, 5.0);
    assert_eq!(rover.truth().collisions, 2);
}

#[test]
fn an_object_beside_a_turning_rover_stops_the_swing_of_its_corner() {
    // A cup just off the front left corner: a tight left turn swings that corner
    // into it.
    let world = World {
        objects: vec![crate::world::config::ObstacleObject {
            kind: ObjectKind::Cup,
            x: HALF_LENGTH_M - 0.05,
            y: 0.18 + 0.045 + 0.002,
            radius_m: 0.045,
            height_m: 0.11,
            color: [200, 20, 25],
        }],
        ..ideal_world()
    };
    let mut rover = RoverWorld::new(&world, 1);
    let mut t = ServoTargets::default();
    t.positions[0][..6].fill(drive_position(4));
    t.positions[1][..4].copy_from_slice(&ackermann_positions(0.45));
    run(&mut rover, &t, 5.0);
    let truth = rover.truth();
    assert_eq!(truth.collisions, 1, "{truth:?}");
    assert!(
        truth.heading.abs() < 0.5,
        "it turned through the cup: {truth:?}"
    );
}

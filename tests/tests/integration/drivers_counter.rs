//! The counter-board driver against hal-sim's AM9513A board on its port-bus socket.

use std::time::{Duration, Instant};

use rover_fw::drivers::counter::{
    CounterId, Direction, EncoderConfig, EncoderWheels, WHEELS, Wheel, WheelCounter,
};
use rover_fw::drivers::sv203::{DriveCalibration, SpeedLevel};

use super::drivers_harness::{quiet_world, servo, start};

const METRES_PER_COUNT: f64 = 0.001_866;

fn encoders() -> EncoderConfig {
    EncoderConfig {
        counters: [1, 2, 3, 4, 5, 6].map(|n| CounterId::new(n).expect("counter 1-10")),
        metres_per_count: METRES_PER_COUNT,
    }
}

#[test]
fn counters_follow_pulses_across_the_16_bit_wrap_into_64_bit_totals() {
    let rig = start("counter-wrap", quiet_world());
    // 40000 counts between samples is no wheel's travel, so the plausibility
    // bound is lifted: this test is about the wrap arithmetic.
    let mut wheels = EncoderWheels::new(rig.counter_board(), encoders())
        .expect("board set up")
        .with_max_counts_per_sample(u16::MAX);
    let before = wheels.sample().expect("first sample");
    // More than a wrap on the front-left wheel, two on the rear-right (chip 2).
    rig.sim.feed_encoder_pulses(1, 40_000);
    wheels.sample().expect("mid sample");
    rig.sim.feed_encoder_pulses(1, 40_000);
    rig.sim.feed_encoder_pulses(6, 65_536 + 5);
    let after = wheels.sample().expect("sample after the wrap");
    let fl = Wheel::FrontLeft.index();
    let rr = Wheel::RearRight.index();
    assert_eq!(after.counts[fl] - before.counts[fl], 80_000);
    // The rover stands still, so only the fed pulses count: a full wrap between
    // two samples is invisible, and exactly the 5 beyond it remain.
    assert_eq!(after.counts[rr] - before.counts[rr], 5);
    assert!((after.metres[fl] - before.metres[fl] - 80_000.0 * METRES_PER_COUNT).abs() < 1e-9);
}

#[test]
fn counted_travel_matches_the_simulated_wheels_while_driving_and_reversing() {
    let rig = start("counter-drive", quiet_world());
    let mut wheels = EncoderWheels::new(rig.counter_board(), encoders()).expect("board set up");
    let mut boards = rig.servos();
    let cal = DriveCalibration::default();
    let mut truth_before = rig.sim.truth();
    let mut counted_before = wheels.sample().expect("first sample");
    for (direction, level, sign) in [(Direction::Forward, 5, 1), (Direction::Reverse, -3, -1)] {
        for wheel in Wheel::ALL {
            wheels.set_direction(wheel, direction);
        }
        let level = SpeedLevel::new(level).expect("level");
        let moves: Vec<_> = (1..=6)
            .map(|n| (servo(1, n), cal.position(level)))
            .collect();
        boards.move_servos(&moves).expect("drive servos set");
        // Drive until every wheel has turned a good number of counts (about 1.5 s
        // at these levels), however slowly this thread is scheduled.
        let turned = wait_until(|| {
            let truth = rig.sim.truth();
            (0..WHEELS)
                .all(|i| truth.wheels[i].encoder_count - truth_before.wheels[i].encoder_count >= 40)
        });
        assert!(
            turned,
            "not every wheel turned 40 counts: {:?}, servo line {:?}",
            rig.sim.truth().wheels,
            rig.sim.sv203_stats()
        );
        let stop: Vec<_> = (1..=6)
            .map(|n| (servo(1, n), cal.position(SpeedLevel::STOP)))
            .collect();
        boards.move_servos(&stop).expect("drive servos stopped");
        // Commanded stop: pulses still coming while the wheel coasts keep the sign.
        for wheel in Wheel::ALL {
            wheels.set_direction(wheel, Direction::Stopped);
        }
        // The exact count below needs every pulse in: wait until the servos have
        // slewed back into the stop band and no wheel turns.
        let stopped = wait_until(|| {
            rig.sim
                .truth()
                .wheels
                .iter()
                .all(|w| w.rim_speed_mps == 0.0)
        });
        assert!(
            stopped,
            "a wheel still turns after the stop: {:?}, servo line {:?}",
            rig.sim.truth().wheels,
            rig.sim.sv203_stats()
        );
        let counted = wheels.sample().expect("sample after the leg");
        let truth = rig.sim.truth();
        assert!(
            truth.wheels.iter().all(|w| w.rim_speed_mps == 0.0),
            "a wheel turned again after the stop: {:?}",
            truth.wheels
        );
        for i in 0..WHEELS {
            let pulses =
                (truth.wheels[i].encoder_count - truth_before.wheels[i].encoder_count) as i64;
            assert!(pulses > 30, "wheel {i} barely moved: {pulses}");
            let counts = counted.counts[i] - counted_before.counts[i];
            assert_eq!(counts, sign * pulses, "wheel {i}, leg {direction:?}");
            // The truth counts rolled distance without a sign.
            let rolled = truth.wheels[i].distance_m - truth_before.wheels[i].distance_m;
            let metres = counted.metres[i] - counted_before.metres[i];
            assert!(
                (metres.abs() - rolled.abs()).abs() <= 2.0 * METRES_PER_COUNT,
                "wheel {i}: {metres} m vs {rolled} m"
            );
        }
        truth_before = truth;
        counted_before = counted;
    }
}

/// Waits until `cond` holds, for at most ten seconds (the machine may be loaded);
/// whether it came to hold.
fn wait_until(mut cond: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !cond() {
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    true
}

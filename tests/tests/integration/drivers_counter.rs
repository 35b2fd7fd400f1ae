//! The counter-board driver against hal-sim's AM9513A board on its port-bus socket.

use std::time::Duration;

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
    let mut wheels = EncoderWheels::new(rig.counter_board(), encoders()).expect("board set up");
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
    assert!(
        after.counts[rr] - before.counts[rr] >= 5,
        "a full wrap between samples is invisible"
    );
    assert!((after.metres[fl] - before.metres[fl] - 80_000.0 * METRES_PER_COUNT).abs() < 1e-9);
}

#[test]
fn counted_travel_matches_the_simulated_wheels_while_driving_and_reversing() {
    let rig = start("counter-drive", quiet_world());
    let mut wheels = EncoderWheels::new(rig.counter_board(), encoders()).expect("board set up");
    let mut boards = rig.servos();
    let cal = DriveCalibration::default();
    let start_truth = rig.sim.truth();
    wheels.sample().expect("first sample");
    for (direction, level) in [(Direction::Forward, 5), (Direction::Reverse, -3)] {
        for wheel in Wheel::ALL {
            wheels.set_direction(wheel, direction);
        }
        let level = SpeedLevel::new(level).expect("level");
        let moves: Vec<_> = (1..=6)
            .map(|n| (servo(1, n), cal.position(level)))
            .collect();
        boards.move_servos(&moves).expect("drive servos set");
        std::thread::sleep(Duration::from_millis(1500));
        let stop: Vec<_> = (1..=6)
            .map(|n| (servo(1, n), cal.position(SpeedLevel::STOP)))
            .collect();
        boards.move_servos(&stop).expect("drive servos stopped");
        wheels.set_direction(Wheel::FrontLeft, Direction::Stopped);
        std::thread::sleep(Duration::from_millis(500));
        wheels.sample().expect("sample after the leg");
    }
    let travel = wheels.sample().expect("final sample");
    let truth = rig.sim.truth();
    for i in 0..WHEELS {
        let pulses = truth.wheels[i].encoder_count - start_truth.wheels[i].encoder_count;
        assert!(pulses > 100, "wheel {i} barely moved: {pulses}");
        // Forward then back at a lower level: net travel forward, all pulses accounted for.
        assert!(
            travel.counts[i] > 0 && travel.counts[i].unsigned_abs() < pulses,
            "wheel {i}: {travel:?}"
        );
    }
}

//! Wheel travel from the encoder counters: wrap, sign and scale.

use super::*;
use crate::drivers::mock::MockPorts;

const MM_PER_COUNT: f64 = 0.001_866;

fn config() -> EncoderConfig {
    let ids = [1, 2, 3, 6, 7, 8].map(|n| CounterId::new(n).unwrap());
    EncoderConfig {
        counters: ids,
        metres_per_count: MM_PER_COUNT,
    }
}

/// Queues the hold-register bytes (low, high) of one sample of six counters.
fn queue_sample(ports: &mut MockPorts, raw: [u16; WHEELS]) {
    for value in raw {
        ports.reads.extend(value.to_le_bytes());
    }
}

fn wheels() -> EncoderWheels<MockPorts> {
    EncoderWheels::new(
        Am9513::new(MockPorts::default(), Am9513Config::default()),
        config(),
    )
    .unwrap()
}

#[test]
fn travel_is_counts_times_the_distance_per_count() {
    let mut w = wheels();
    queue_sample(&mut w.board_mut().io, [150, 0, 0, 0, 0, 300]);
    let travel = w.sample().unwrap();
    assert_eq!(travel.counts, [150, 0, 0, 0, 0, 300]);
    // 150 counts is one wheel revolution (thesis §5.2.2).
    assert!((travel.metres[0] - 150.0 * MM_PER_COUNT).abs() < 1e-12);
}

#[test]
fn the_16_bit_wrap_is_carried_into_the_64_bit_total() {
    let mut w = wheels();
    let mut total = 0i64;
    let mut raw = 0u16;
    // Steps just under the plausible maximum, so only the wrap is exercised.
    let step = DEFAULT_MAX_COUNTS_PER_SAMPLE;
    for _ in 0..100 {
        raw = raw.wrapping_add(step);
        total += i64::from(step);
        queue_sample(&mut w.board_mut().io, [raw; WHEELS]);
        let travel = w.sample().unwrap();
        assert_eq!(travel.counts, [total; WHEELS]);
    }
    assert!(total > i64::from(u16::MAX));
}

#[test]
fn a_board_reset_is_dropped_and_counted_instead_of_adding_a_wrapped_jump() {
    let mut w = wheels();
    queue_sample(&mut w.board_mut().io, [500; WHEELS]);
    assert_eq!(w.sample().unwrap().counts, [500; WHEELS]);
    // The board re-powers on the middle-left wheel's chip side only: that
    // wheel reads 3 again, which modulo 2^16 would be 65039 counts (121 m).
    queue_sample(&mut w.board_mut().io, [520, 3, 520, 520, 520, 520]);
    let travel = w.sample().unwrap();
    assert_eq!(travel.counts, [520, 500, 520, 520, 520, 520]);
    assert_eq!(w.stats().implausible_jumps, 1);
    // Re-synced to the new raw count: travel goes on from there.
    queue_sample(&mut w.board_mut().io, [530, 13, 530, 530, 530, 530]);
    assert_eq!(w.sample().unwrap().counts, [530, 510, 530, 530, 530, 530]);
    assert_eq!(w.stats().implausible_jumps, 1);
}

#[test]
fn the_plausible_maximum_per_sample_can_be_raised() {
    let mut w = wheels().with_max_counts_per_sample(u16::MAX);
    queue_sample(&mut w.board_mut().io, [40_000; WHEELS]);
    assert_eq!(w.sample().unwrap().counts, [40_000; WHEELS]);
    assert_eq!(w.stats().implausible_jumps, 0);
    let mut w = wheels().with_max_counts_per_sample(10);
    queue_sample(&mut w.board_mut().io, [10, 11, 0, 0, 0, 0]);
    assert_eq!(w.sample().unwrap().counts, [10, 0, 0, 0, 0, 0]);
    assert_eq!(w.stats().implausible_jumps, 1);
}

#[test]
fn the_sign_of_motion_comes_from_the_commanded_direction() {
    let mut w = wheels();
    queue_sample(&mut w.board_mut().io, [100; WHEELS]);
    w.sample().unwrap();
    w.set_direction(Wheel::FrontLeft, Direction::Reverse);
    w.set_direction(Wheel::RearRight, Direction::Stopped);
    queue_sample(&mut w.board_mut().io, [160; WHEELS]);
    let travel = w.sample().unwrap();
    assert_eq!(travel.counts[Wheel::FrontLeft.index()], 40);
    assert_eq!(travel.counts[Wheel::MiddleLeft.index()], 160);
    // Stopped: coasting counts keep the last direction (forward here).
    assert_eq!(travel.counts[Wheel::RearRight.index()], 160);
}

/// Odometry code written against the trait only: the middle wheels' travel
/// difference, which turning in place makes large.
fn left_minus_right<W: WheelCounter>(w: &mut W) -> Result<f64, W::Error> {
    let t = w.sample()?;
    Ok(t.metres[Wheel::MiddleLeft.index()] - t.metres[Wheel::MiddleRight.index()])
}

#[test]
fn code_written_against_the_counter_trait_reads_the_drivers_signed_scaled_travel() {
    let mut encoders = wheels();
    queue_sample(&mut encoders.board_mut().io, [0, 100, 0, 0, 100, 0]);
    assert_eq!(left_minus_right(&mut encoders), Ok(0.0));
    // Turning in place to the right: the left side forward, the right side
    // backward, both counting up on their single-channel encoders.
    WheelCounter::set_direction(&mut encoders, Wheel::MiddleRight, Direction::Reverse);
    queue_sample(&mut encoders.board_mut().io, [0, 160, 0, 0, 140, 0]);
    let turn = left_minus_right(&mut encoders).unwrap();
    // Left: 100 + 60 counts; right: 100 - 40 counts.
    let expected = (160.0 - 60.0) * MM_PER_COUNT;
    assert!((turn - expected).abs() < 1e-12, "{turn} vs {expected}");
}

#[test]
fn all_six_wheels_are_latched_by_one_save_per_chip() {
    let mut w = wheels();
    queue_sample(&mut w.board_mut().io, [0; WHEELS]);
    w.board_mut().io.log.clear();
    w.sample().unwrap();
    let log = &w.release().io.log;
    use crate::drivers::mock::PortAccess::Write;
    assert_eq!(log[0], Write(0x301, op::SAVE | 0b111));
    assert_eq!(log[1], Write(0x305, op::SAVE | 0b111));
}

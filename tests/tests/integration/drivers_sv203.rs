//! The SV203 driver against hal-sim's servo boards on a pty at 9600 baud.

use std::time::{Duration, Instant};

use hal_sim::{Sv203Pair, World};
use rover_fw::drivers::mock::{MockDelay, MockSerial};
use rover_fw::drivers::sv203::{
    BoardId, DriveCalibration, OutputScheduler, SchedulerConfig, ServoPosition, SpeedLevel, Sv203,
    Sv203Config, Sv203Error,
};

use super::drivers_harness::{quiet_world, servo, start};

#[test]
fn servos_reach_the_commanded_positions_in_the_emulator() {
    let rig = start("sv203-positions", quiet_world());
    let mut boards = rig.servos();
    let moves: Vec<_> = (1..=6)
        .map(|n| (servo(1, n), ServoPosition(100 + 10 * n)))
        .chain((1..=4).map(|n| (servo(2, n), ServoPosition(60 + 20 * n))))
        .collect();
    let lines = boards.move_servos(&moves).expect("moves are written");
    // Two servos per line at most once positions have three digits.
    assert!(lines <= 6, "{lines} lines");
    for &(address, position) in &moves {
        let board = address.board.0;
        assert_eq!(
            rig.sim.servo_position(board, address.servo.get()),
            Some(position.0),
            "{address}"
        );
        assert_eq!(
            boards.servo_position(address).expect("RR answers"),
            position,
            "{address} read back"
        );
    }
    let stats = rig.sim.sv203_stats();
    assert_eq!(
        (stats.dropped_too_fast, stats.dropped_too_long),
        (0, 0),
        "{stats:?}"
    );
}

#[test]
fn relative_moves_ram_writes_and_adc_reads_go_through_the_emulator() {
    let rig = start("sv203-reads", quiet_world());
    let mut boards = rig.servos();
    boards
        .move_servo(servo(2, 3), ServoPosition(100))
        .expect("move");
    boards
        .move_relative(servo(2, 3), -20)
        .expect("relative move");
    assert_eq!(rig.sim.servo_position(2, 3), Some(80));
    boards.write_ram(BoardId(1), 57, 33).expect("RAM write");
    assert_eq!(rig.sim.servo_position(1, 7), Some(33));
    let adc = World::default().sv203.adc;
    assert_eq!(
        boards.read_adc(BoardId(1), 1).expect("AD1 answers"),
        u16::from(adc[0][0])
    );
    assert_eq!(
        boards.read_adc(BoardId(1), 2).expect("AD2 answers"),
        u16::from(adc[0][1])
    );
    let help = boards.help(BoardId(1)).expect("help text");
    assert!(help.contains("SV203"), "{help:?}");
}

#[test]
fn the_scheduler_at_50_hz_leaves_every_servo_on_its_newest_target() {
    let rig = start("sv203-scheduler", quiet_world());
    let mut boards = rig.servos();
    let servos: Vec<_> = (1..=6)
        .map(|n| servo(1, n))
        .chain((1..=4).map(|n| servo(2, n)))
        .collect();
    let mut scheduler =
        OutputScheduler::new::<()>(SchedulerConfig::default(), &servos).expect("ten servos fit");
    let period = Duration::from_millis(20);
    let start = Instant::now();
    let mut last = vec![0u8; servos.len()];
    for cycle in 0..50u32 {
        for (i, &address) in servos.iter().enumerate() {
            last[i] = 60 + ((cycle * 7 + i as u32 * 11) % 130) as u8;
            scheduler
                .set_target::<()>(address, ServoPosition(last[i]))
                .expect("mapped servo");
        }
        for line in scheduler.step(period.as_secs_f64() * 1e6).lines {
            boards.send_line(&line).expect("line is written");
        }
        let next = start + period * (cycle + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    // Then the loop keeps running with steady targets: everything pending goes
    // out, and the idle-time refresh repairs any line the emulator refused.
    for _ in 0..75 {
        for line in scheduler.step(period.as_secs_f64() * 1e6).lines {
            boards.send_line(&line).expect("line is written");
        }
        std::thread::sleep(period);
    }
    for (i, &address) in servos.iter().enumerate() {
        assert_eq!(
            rig.sim.servo_position(address.board.0, address.servo.get()),
            Some(last[i]),
            "{address}"
        );
    }
    assert_eq!(rig.sim.sv203_stats().dropped_too_long, 0);
    assert!(
        scheduler.stats().coalesced > 0,
        "50 Hz with ten servos must coalesce"
    );
}

#[test]
fn unsafe_speed_levels_never_reach_the_board() {
    let rig = start("sv203-speed", quiet_world());
    let mut boards = rig.servos();
    let cal = DriveCalibration::default();
    let err = boards
        .set_speed(servo(1, 1), SpeedLevel::new(9).expect("level"), &cal)
        .unwrap_err();
    assert!(
        matches!(err, Sv203Error::UnsafeSpeed { level: 9, limit: 6 }),
        "{err}"
    );
    boards
        .set_speed(servo(1, 1), SpeedLevel::new(4).expect("level"), &cal)
        .expect("safe level");
    let position = rig.sim.servo_position(1, 1).expect("servo exists");
    assert_eq!(cal.level(ServoPosition(position)).get(), 4);
}

/// Feeds what a driver wrote to an emulated pair of boards, one byte time per
/// byte and the board's gap after every CR, and returns the boards.
fn boards_after(wire: &[u8]) -> Sv203Pair {
    let mut pair = Sv203Pair::new(hal_sim::Sv203Config::default());
    let mut at = Duration::ZERO;
    for &byte in wire {
        at += Sv203Pair::byte_time();
        pair.feed(byte, at);
        if byte == b'\r' {
            at += Duration::from_millis(5);
        }
    }
    pair.poll(at + Duration::from_secs(1));
    pair
}

#[test]
fn a_line_cut_by_a_write_error_never_moves_a_servo_of_the_emulated_boards() {
    let mut line = MockSerial::default();
    // The cable goes after `BD2SV1M1` of `BD2SV1M128`.
    line.fail_write_after = Some(8);
    let mut boards = Sv203::new(line, MockDelay::default(), Sv203Config::default());
    boards
        .move_servo(servo(2, 1), ServoPosition(128))
        .expect_err("the write fails part-way");
    boards
        .move_servo(servo(2, 2), ServoPosition(100))
        .expect("the next line goes out");
    let wire = boards.release().0.written;
    let pair = boards_after(&wire);
    // Steering servo 1 stays straight instead of swinging to position 1, and the
    // next line is not swallowed into the cut one.
    assert_eq!(pair.servo_position(2, 1), Some(128));
    assert_eq!(pair.servo_position(2, 2), Some(100));
    assert_eq!(pair.stats().dropped_too_long, 1);
    // What the cut line alone would have done.
    assert_eq!(boards_after(b"BD2SV1M1\r").servo_position(2, 1), Some(1));
}

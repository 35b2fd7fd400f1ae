//! Behaviour of the output scheduler, in loop time (no serial line involved).

use super::*;
use crate::drivers::sv203::{BoardId, ServoId};

fn addr(board: u8, servo: u8) -> ServoAddress {
    ServoAddress {
        board: BoardId(board),
        servo: ServoId::new(servo).unwrap(),
    }
}

/// The rover's ten moving servos: six drive on board 1, four steering on board 2.
fn rover_servos() -> std::vec::Vec<ServoAddress> {
    (1..=6)
        .map(|n| addr(1, n))
        .chain((1..=4).map(|n| addr(2, n)))
        .collect()
}

fn scheduler() -> OutputScheduler {
    OutputScheduler::new::<()>(SchedulerConfig::default(), &rover_servos()).unwrap()
}

fn texts(report: &StepReport) -> std::vec::Vec<&str> {
    report.lines.iter().map(Line::as_str).collect()
}

#[test]
fn only_servos_whose_target_changed_are_sent() {
    let mut s = scheduler();
    s.set_target::<()>(addr(1, 1), ServoPosition(150)).unwrap();
    s.set_target::<()>(addr(2, 4), ServoPosition(100)).unwrap();
    let first = s.step(100_000.0);
    // Both would take 21 characters with the CR: one line each.
    assert_eq!(texts(&first), ["BD1SV1M150", "BD2SV4M100"]);
    s.set_target::<()>(addr(1, 1), ServoPosition(150)).unwrap();
    let second = s.step(100_000.0);
    assert!(
        second.lines.is_empty(),
        "unchanged targets went out again: {second:?}"
    );
    assert_eq!(second.pending, 0);
}

#[test]
fn a_step_never_plans_more_wire_time_than_its_share_of_the_loop() {
    for hz in [10.0, 20.0, 50.0, 200.0] {
        let mut s = scheduler();
        let dt = 1e6 / hz;
        for cycle in 0..200u32 {
            for (i, a) in rover_servos().into_iter().enumerate() {
                let p = 60 + ((cycle * 7 + i as u32 * 13) % 130) as u8;
                s.set_target::<()>(a, ServoPosition(p)).unwrap();
            }
            s.step(dt);
        }
        let stats = s.stats();
        let one_line = SchedulerConfig::default().line.line_cost_us(MAX_LINE_CHARS);
        assert!(
            stats.wire_us <= stats.elapsed_us * 0.95 + one_line,
            "{hz} Hz: {} us of wire in {} us",
            stats.wire_us,
            stats.elapsed_us
        );
        assert!(
            stats.wire_us >= stats.elapsed_us * 0.80,
            "{hz} Hz: line left idle"
        );
    }
}

#[test]
fn a_target_replaced_before_it_went_out_is_coalesced_to_the_newest() {
    let mut s = scheduler();
    s.set_target::<()>(addr(1, 1), ServoPosition(140)).unwrap();
    s.set_target::<()>(addr(1, 1), ServoPosition(160)).unwrap();
    let report = s.step(50_000.0);
    assert_eq!(texts(&report), ["BD1SV1M160"]);
    assert_eq!(s.stats().coalesced, 1);
}

#[test]
fn every_servo_gets_its_turn_when_the_loop_asks_for_more_than_the_line_carries() {
    let mut s = scheduler();
    let servos = rover_servos();
    let mut last_sent = vec![0u32; servos.len()];
    let mut worst_wait = 0;
    for cycle in 1..=500u32 {
        for (i, &a) in servos.iter().enumerate() {
            let p = 60 + ((cycle * 3 + i as u32) % 120) as u8;
            s.set_target::<()>(a, ServoPosition(p)).unwrap();
        }
        let report = s.step(20_000.0);
        for line in &report.lines {
            for (i, a) in servos.iter().enumerate() {
                // Lines restate the board only when it changes, so look for `SVn` after `BDb`.
                if line_moves(line.as_str(), *a) {
                    worst_wait = worst_wait.max(cycle - last_sent[i]);
                    last_sent[i] = cycle;
                }
            }
        }
    }
    // 50 Hz leaves ~19 ms a cycle: one two-servo line every cycle or so, so each of
    // the ten servos waits about five to seven cycles, never unboundedly.
    assert!(worst_wait <= 8, "a servo waited {worst_wait} cycles");
    assert!(
        last_sent.iter().all(|&c| c > 490),
        "some servo starved: {last_sent:?}"
    );
}

fn line_moves(line: &str, a: ServoAddress) -> bool {
    let mut board = None;
    let mut rest = line;
    while !rest.is_empty() {
        if let Some(tail) = rest.strip_prefix("BD") {
            let digits: String = tail.chars().take_while(char::is_ascii_digit).collect();
            board = digits.parse::<u8>().ok();
            rest = &tail[digits.len()..];
        } else if let Some(tail) = rest.strip_prefix("SV") {
            let digits: String = tail.chars().take_while(char::is_ascii_digit).collect();
            if board == Some(a.board.0) && digits.parse::<u8>().ok() == Some(a.servo.get()) {
                return true;
            }
            rest = &tail[digits.len()..];
        } else {
            rest = &rest[1..];
        }
    }
    false
}

#[test]
fn unchanged_targets_are_refreshed_with_spare_wire_time_once_they_are_old() {
    let mut s = scheduler();
    s.set_target::<()>(addr(1, 5), ServoPosition(140)).unwrap();
    assert_eq!(s.step(100_000.0).moves, 1);
    for _ in 0..9 {
        assert_eq!(s.step(100_000.0).moves, 0, "refreshed too early");
    }
    // One second after it went out, the idle line repeats it (a lost line heals).
    assert_eq!(texts(&s.step(100_000.0)), ["BD1SV5M140"]);
    assert_eq!(s.stats().refreshed, 1);
}

#[test]
fn refreshes_never_take_wire_time_from_changed_targets() {
    let mut s = scheduler();
    let servos = rover_servos();
    for cycle in 0..300u32 {
        for (i, &a) in servos.iter().enumerate() {
            s.set_target::<()>(a, ServoPosition(60 + ((cycle + i as u32) % 100) as u8))
                .unwrap();
        }
        s.step(20_000.0);
    }
    assert_eq!(s.stats().refreshed, 0);
}

#[test]
fn after_a_reconnect_every_target_is_sent_again() {
    let mut s = scheduler();
    s.set_target::<()>(addr(2, 1), ServoPosition(90)).unwrap();
    assert_eq!(s.step(100_000.0).moves, 1);
    assert_eq!(s.step(100_000.0).moves, 0);
    s.resend_all();
    assert_eq!(texts(&s.step(100_000.0)), ["BD2SV1M90"]);
}

#[test]
fn unsafe_speed_levels_are_refused_before_they_become_targets() {
    let mut s = scheduler();
    let cal = crate::drivers::sv203::DriveCalibration::default();
    let fast = crate::drivers::sv203::SpeedLevel::new(-7).unwrap();
    let err = s.set_speed::<()>(addr(1, 4), fast, &cal).unwrap_err();
    assert_eq!(err, Sv203Error::UnsafeSpeed { level: 7, limit: 6 });
    assert!(s.step(100_000.0).lines.is_empty());
    let cruise = crate::drivers::sv203::SpeedLevel::new(4).unwrap();
    s.set_speed::<()>(addr(1, 4), cruise, &cal).unwrap();
    assert_eq!(texts(&s.step(100_000.0)), ["BD1SV4M152"]);
}

#[test]
fn servos_outside_the_map_are_refused() {
    let mut s = scheduler();
    let err = s
        .set_target::<()>(addr(2, 8), ServoPosition(90))
        .unwrap_err();
    assert_eq!(err, Sv203Error::UnknownServo(addr(2, 8)));
}

#[test]
fn a_nan_steering_angle_is_refused_and_the_servo_keeps_its_last_target() {
    let mut s = scheduler();
    let cal = SteeringCalibration::default();
    s.set_steering::<()>(addr(2, 1), SteeringAngle(0.1), &cal)
        .unwrap();
    assert_eq!(texts(&s.step(100_000.0)), ["BD2SV1M136"]);
    assert_eq!(
        s.set_steering::<()>(addr(2, 1), SteeringAngle(f64::NAN), &cal),
        Err(Sv203Error::NonFiniteAngle)
    );
    let after = s.step(100_000.0);
    assert!(
        after.lines.is_empty(),
        "a refused angle went out: {after:?}"
    );
}

//! Wire-level tests of the SV203 driver against `spec/vectors/sv203.json`.

use super::*;
use crate::drivers::mock::{MockDelay, MockSerial};
use crate::drivers::vectors;

fn addr(board: u8, servo: u8) -> ServoAddress {
    ServoAddress {
        board: BoardId(board),
        servo: ServoId::new(servo).unwrap(),
    }
}

/// A line whose boards answer each read from `replies`, in order.
fn driver_with_replies(replies: Vec<String>) -> Sv203<MockSerial, MockDelay> {
    let mut replies = replies.into_iter();
    let serial = MockSerial::with_responder(move |written| {
        let text = String::from_utf8_lossy(written);
        let is_read = ["RR", "AD", "RE", "SI", "?"]
            .iter()
            .any(|r| text.contains(r));
        if is_read {
            replies.next().map(String::into_bytes).unwrap_or_default()
        } else {
            Vec::new()
        }
    });
    Sv203::new(serial, MockDelay::default(), Sv203Config::default())
}

fn written(driver: Sv203<MockSerial, MockDelay>) -> String {
    let (serial, _) = driver.release();
    String::from_utf8(serial.written).unwrap()
}

/// Runs the driver calls that reproduce vector case `index`, returning what the reads answered.
fn run_case(index: usize, sv: &mut Sv203<MockSerial, MockDelay>) -> Vec<u8> {
    let mut answers = Vec::new();
    match index {
        0 => {
            sv.move_servo(addr(1, 1), ServoPosition(77)).unwrap();
            answers.push(sv.servo_position(addr(1, 1)).unwrap().0);
        }
        4 => {
            sv.move_servo(addr(2, 3), ServoPosition(200)).unwrap();
            answers.push(sv.servo_position(addr(1, 3)).unwrap().0);
            answers.push(sv.servo_position(addr(2, 3)).unwrap().0);
        }
        5 => sv.move_servo(addr(0, 4), ServoPosition(90)).unwrap(),
        6 => {
            sv.move_servo(addr(1, 1), ServoPosition(100)).unwrap();
            sv.on_board(BoardId(1), &[Command::MoveRelative(10)])
                .unwrap();
            answers.push(sv.read_ram(BoardId(1), 51).unwrap());
            sv.on_board(BoardId(1), &[Command::MoveRelative(-20)])
                .unwrap();
            answers.push(sv.read_ram(BoardId(1), 51).unwrap());
        }
        8 => {
            sv.write_ram(BoardId(1), 51, 20).unwrap();
            answers.push(sv.servo_position(addr(1, 1)).unwrap().0);
        }
        _ => unreachable!("case {index} has no driver sequence"),
    }
    answers
}

#[test]
fn driver_writes_exactly_the_vector_lines_and_parses_the_vector_replies() {
    let cases = vectors::load("sv203.json");
    let cases = cases["cases"]
        .as_array()
        .expect("sv203.json has a `cases` array");
    for index in [0, 4, 5, 6, 8] {
        let case = &cases[index];
        let sends: String = case["send"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap())
            .collect();
        let replies: Vec<String> = case["replies"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap().to_owned())
            .collect();
        let expected: Vec<u8> = replies
            .iter()
            .map(|r| r.trim_end().parse().unwrap())
            .collect();
        let mut sv = driver_with_replies(replies);
        let answers = run_case(index, &mut sv);
        assert_eq!(answers, expected, "case {index}: answers");
        assert_eq!(written(sv), sends, "case {index}: wire bytes");
    }
}

#[test]
fn moves_that_exceed_one_line_are_split_at_the_twenty_character_limit_each_naming_its_board() {
    let cases = vectors::load("sv203.json");
    let over_limit = cases["cases"][9]["send"][0].as_str().unwrap();
    assert!(
        over_limit.len() > MAX_LINE_CHARS,
        "vector case 10 is the over-long line"
    );
    let mut sv = driver_with_replies(Vec::new());
    let moves: Vec<_> = (1..=4)
        .map(|n| (addr(1, n), ServoPosition(10 * n)))
        .collect();
    assert_eq!(sv.move_servos(&moves).unwrap(), 2);
    assert_eq!(written(sv), "BD1SV1M10SV2M20\rBD1SV3M30SV4M40\r");
}

#[test]
fn each_line_waits_for_its_own_wire_time_and_the_board_gap() {
    let mut sv = driver_with_replies(Vec::new());
    sv.move_servo(addr(1, 3), ServoPosition(85)).unwrap();
    let (serial, delay) = sv.release();
    assert_eq!(serial.written, b"BD1SV3M85\r");
    // 10 characters of 10 bits at 9600 baud, then the board's gap (devices.md §1).
    let expected = (10.0 * 10.0 * 1e6 / 9600.0 + f64::from(DEFAULT_LINE_GAP_US)).ceil() as u64;
    const { assert!(DEFAULT_LINE_GAP_US >= 3_000) };
    assert_eq!(delay.total_us(), expected);
}

#[test]
fn a_silent_board_gives_a_timeout_error_naming_the_board() {
    let mut sv = driver_with_replies(Vec::new());
    let err = sv.read_adc(BoardId(2), 1).unwrap_err();
    assert_eq!(
        err,
        Sv203Error::Timeout {
            board: 2,
            timeout_ms: 100
        }
    );
    assert!(err.to_string().contains("board 2"));
}

#[test]
fn a_garbled_answer_is_a_bad_reply_not_a_number() {
    let mut sv = driver_with_replies(vec!["1x7\r".into()]);
    assert_eq!(
        sv.read_adc(BoardId(1), 1),
        Err(Sv203Error::BadReply { board: 1 })
    );
}

#[test]
fn a_stale_answer_waiting_on_the_line_is_discarded_before_a_read() {
    let mut sv = driver_with_replies(vec!["42\r".into()]);
    sv.serial_mut().push_input(b"999\r");
    assert_eq!(sv.read_adc(BoardId(1), 3), Ok(42));
}

#[test]
fn reads_addressed_to_every_board_are_refused() {
    let mut sv = driver_with_replies(Vec::new());
    assert_eq!(
        sv.read_ram(BoardId::ALL, 51),
        Err(Sv203Error::BroadcastRead)
    );
    assert!(written(sv).is_empty());
}

#[test]
fn speed_levels_above_the_safe_limit_are_refused_unless_allowed() {
    let cal = DriveCalibration::default();
    let mut sv = driver_with_replies(Vec::new());
    let fast = SpeedLevel::new(8).unwrap();
    assert_eq!(
        sv.set_speed(addr(1, 1), fast, &cal),
        Err(Sv203Error::UnsafeSpeed { level: 8, limit: 6 })
    );
    sv.set_speed(addr(1, 1), SpeedLevel::new(-4).unwrap(), &cal)
        .unwrap();
    assert_eq!(written(sv), "BD1SV1M104\r");

    let config = Sv203Config {
        allow_unsafe_speed: true,
        ..Sv203Config::default()
    };
    let mut sv = Sv203::new(MockSerial::default(), MockDelay::default(), config);
    sv.set_speed(addr(1, 1), fast, &cal).unwrap();
    assert_eq!(written(sv), "BD1SV1M168\r");
}

#[test]
fn pins_delays_spi_and_eeprom_commands_go_out_as_spelled() {
    let mut sv = driver_with_replies(vec!["7\r".into(), "200\r".into()]);
    sv.pin(BoardId(1), Command::PinSet(2)).unwrap();
    sv.pin(BoardId(1), Command::PinToggle(2)).unwrap();
    sv.board_delay(BoardId(1), 250).unwrap();
    sv.spi_out(BoardId(2), 171).unwrap();
    sv.write_eeprom(BoardId(2), 8190, 9).unwrap();
    assert_eq!(sv.read_eeprom(BoardId(2), 8190), Ok(7));
    assert_eq!(sv.spi_in(BoardId(2)), Ok(200));
    assert!(matches!(
        sv.pin(BoardId(1), Command::PinSet(9)),
        Err(Sv203Error::OutOfRange { .. })
    ));
    assert_eq!(
        written(sv),
        "BD1PS2\rPT2\rD250\rBD2SO171\rWE8190 9\rRE8190\rSI\r"
    );
}

#[test]
fn every_moving_line_names_its_board_even_when_it_is_already_selected() {
    let mut sv = driver_with_replies(Vec::new());
    sv.move_servo(addr(2, 1), ServoPosition(90)).unwrap();
    sv.move_servo(addr(2, 2), ServoPosition(95)).unwrap();
    sv.move_relative(addr(2, 2), 3).unwrap();
    // Were the second line lost, the third would still move board 2's servo.
    assert_eq!(written(sv), "BD2SV1M90\rBD2SV2M95\rBD2SV2I3\r");
}

#[test]
fn a_nan_or_infinite_steering_angle_is_refused_and_nothing_is_sent() {
    let cal = SteeringCalibration::default();
    let mut sv = driver_with_replies(Vec::new());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_eq!(
            sv.set_steering(addr(2, 1), SteeringAngle(bad), &cal),
            Err(Sv203Error::NonFiniteAngle),
            "{bad}"
        );
    }
    sv.set_steering(addr(2, 1), SteeringAngle(0.0), &cal)
        .unwrap();
    assert_eq!(written(sv), "BD2SV1M128\r");
}

#[test]
fn a_read_that_times_out_makes_the_next_command_restate_its_board() {
    let mut sv = driver_with_replies(vec!["7\r".into()]);
    assert_eq!(sv.read_adc(BoardId(1), 1), Ok(7));
    assert!(matches!(
        sv.read_adc(BoardId(1), 2),
        Err(Sv203Error::Timeout { board: 1, .. })
    ));
    // The board may have restarted with nothing selected: BD1 goes out again.
    sv.write_ram(BoardId(1), 51, 20).unwrap();
    assert_eq!(written(sv), "BD1AD1\rAD2\rBD1WR51 20\r");
}

#[test]
fn a_read_that_fails_on_the_bus_makes_the_next_command_restate_its_board() {
    let mut sv = driver_with_replies(Vec::new());
    sv.write_ram(BoardId(2), 51, 20).unwrap();
    sv.serial_mut().fail_next = true;
    // The drain before the read hits the failure.
    assert_eq!(
        sv.read_ram(BoardId(2), 51),
        Err(Sv203Error::Serial(crate::drivers::mock::MockError))
    );
    sv.write_ram(BoardId(2), 52, 30).unwrap();
    // A failed port is reopened, so the line break goes first too.
    assert_eq!(written(sv), format!("BD2WR51 20\r{BREAK}BD2WR52 30\r"));
}

#[test]
fn an_answer_of_endless_line_feeds_is_a_bad_reply_not_a_hang() {
    let mut sv = driver_with_replies(vec!["\n".repeat(10_000)]);
    assert_eq!(
        sv.read_adc(BoardId(1), 1),
        Err(Sv203Error::BadReply { board: 1 })
    );
    assert_eq!(sv.serial_mut().input.len(), 10_000 - (MAX_REPLY_DIGITS + 4));
}

/// 21 spaces and CR: a line the boards discard whole, whatever they already hold.
const BREAK: &str = "                     \r";

#[test]
fn a_line_cut_by_a_write_error_is_made_too_long_to_run_before_the_next_line() {
    let mut sv = driver_with_replies(Vec::new());
    sv.serial_mut().fail_write_after = Some(8);
    assert_eq!(
        sv.move_servo(addr(2, 1), ServoPosition(128)),
        Err(Sv203Error::Serial(crate::drivers::mock::MockError))
    );
    sv.move_servo(addr(2, 1), ServoPosition(128)).unwrap();
    sv.move_servo(addr(2, 2), ServoPosition(128)).unwrap();
    assert_eq!(sv.stats().line_breaks, 1);
    // `BD2SV1M1` alone would steer to position 1; padded past 20 characters it is
    // discarded, and the retried line starts clean. Only one break is needed.
    assert_eq!(
        written(sv),
        format!("BD2SV1M1{BREAK}BD2SV1M128\rBD2SV2M128\r")
    );
}

#[test]
fn after_the_line_is_reopened_the_next_line_is_preceded_by_a_break() {
    let mut sv = driver_with_replies(Vec::new());
    sv.on_board(BoardId(1), &[Command::PinSet(1)]).unwrap();
    sv.forget_selection();
    sv.on_board(BoardId(1), &[Command::PinSet(2)]).unwrap();
    assert_eq!(written(sv), format!("BD1PS1\r{BREAK}BD1PS2\r"));
    assert_eq!(LINE_BREAK.len(), MAX_LINE_CHARS + 2);
}

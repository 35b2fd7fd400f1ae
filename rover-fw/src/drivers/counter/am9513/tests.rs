//! Port sequences of the AM9513 driver against `spec/vectors/am9513.json`.

use super::*;
use crate::drivers::mock::{MockPorts, PortAccess};
use crate::drivers::vectors;

fn counter(n: u8) -> CounterId {
    CounterId::new(n).unwrap()
}

/// The vector's steps as absolute port accesses, and the values its reads must see.
fn vector_accesses(case: &serde_json::Value, base: u16) -> (Vec<PortAccess>, Vec<u8>) {
    let mut accesses = Vec::new();
    let mut reads = Vec::new();
    for step in case["steps"].as_array().unwrap() {
        let kind = step[0].as_str().unwrap();
        let a = step[1].as_u64().unwrap() as u16;
        let b = step[2].as_u64().unwrap() as u8;
        match kind {
            "w" => accesses.push(PortAccess::Write(base + a, b)),
            "r" => {
                accesses.push(PortAccess::Read(base + a));
                reads.push(b);
            }
            "pulses" => {}
            other => panic!("unknown vector step {other}"),
        }
    }
    (accesses, reads)
}

fn one_chip_board(reads: Vec<u8>) -> Am9513<MockPorts> {
    let ports = MockPorts {
        log: Vec::new(),
        reads: reads.into(),
    };
    Am9513::new(
        ports,
        Am9513Config {
            chips: 1,
            ..Am9513Config::default()
        },
    )
}

#[test]
fn encoder_setup_and_one_reading_write_exactly_the_vector_sequence() {
    let cases = vectors::load("am9513.json");
    for index in [0, 1] {
        let case = &cases["cases"][index];
        let (expected, reads) = vector_accesses(case, DEFAULT_BASE);
        let want = u16::from_le_bytes([reads[0], reads[1]]);
        let mut board = one_chip_board(reads);
        board.setup_encoders(&[counter(1)]).unwrap();
        let mut out = [0u16; 1];
        board.sample(&[counter(1)], &mut out).unwrap();
        assert_eq!(out[0], want, "{}", case["name"]);
        assert_eq!(board.release().log, expected, "{}", case["name"]);
    }
}

#[test]
fn one_save_latches_both_counters_and_counting_goes_on_after_it() {
    let cases = vectors::load("am9513.json");
    let case = &cases["cases"][2];
    let (expected, reads) = vector_accesses(case, DEFAULT_BASE);
    let mut board = one_chip_board(reads);
    // The vector's own set-up: reset, two modes (load is 0 after reset), load-and-arm both.
    board.init().unwrap();
    board.set_mode(counter(1), encoder_mode(1)).unwrap();
    board.set_mode(counter(2), encoder_mode(2)).unwrap();
    board
        .command_counters(op::LOAD_AND_ARM, &[counter(1), counter(2)])
        .unwrap();
    let mut both = [0u16; 2];
    board.sample(&[counter(1), counter(2)], &mut both).unwrap();
    assert_eq!(both, [10, 7]);
    let mut again = [0u16; 1];
    board.sample(&[counter(1)], &mut again).unwrap();
    assert_eq!(again, [14]);
    assert_eq!(board.release().log, expected);
}

#[test]
fn counters_six_to_ten_live_on_the_second_chip_at_plus_four_and_five() {
    let mut board = Am9513::new(MockPorts::default(), Am9513Config::default());
    board
        .set_mode(counter(7), encoder_mode(counter(7).local()))
        .unwrap();
    board
        .command_counters(op::SAVE, &[counter(1), counter(7), counter(8)])
        .unwrap();
    assert_eq!(
        board.release().log,
        [
            PortAccess::Write(0x305, 0x02),
            PortAccess::Write(0x304, 0x28),
            PortAccess::Write(0x304, 0x02),
            PortAccess::Write(0x301, 0xA1),
            PortAccess::Write(0x305, 0xA6),
        ]
    );
}

#[test]
fn a_counter_on_a_chip_that_is_not_fitted_is_refused() {
    let mut board = one_chip_board(Vec::new());
    assert_eq!(board.read_hold(counter(6)), Err(CounterError::NotFitted(6)));
    assert!(board.release().log.is_empty());
}

#[test]
fn an_empty_slot_reading_all_ones_is_reported_as_no_board() {
    let mut board = one_chip_board(vec![0xFF]);
    assert_eq!(board.probe(), Err(CounterError::NoBoard { base: 0x300 }));
}

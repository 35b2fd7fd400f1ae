use super::*;

const VECTORS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../spec/vectors/sv203.json");

/// Feeds `lines` from `start`, byte after byte at the line rate, `gap` idle between
/// lines; returns the time the last CR arrived.
fn send(pair: &mut Sv203Pair, lines: &[&str], start: Duration, gap: Duration) -> Duration {
    let mut t = start;
    for line in lines {
        for &b in line.as_bytes() {
            t += Sv203Pair::byte_time();
            pair.feed(b, t);
        }
        t += gap;
    }
    t
}

fn pair() -> Sv203Pair {
    Sv203Pair::new(Sv203Config::default())
}

/// Sends `lines` 10 ms after the boards are free, 5 ms apart, and collects everything.
fn run(pair: &mut Sv203Pair, lines: &[&str]) -> Sv203Output {
    let start = pair
        .boards
        .iter()
        .filter_map(|b| b.free_at)
        .max()
        .map_or(Duration::ZERO, |t| t + Duration::from_millis(10));
    let end = send(pair, lines, start, Duration::from_millis(5));
    pair.poll(end + Duration::from_secs(1))
}

/// devices.md §1: a command line is at most 20 characters before the CR.
const SPEC_LINE_LIMIT: usize = 20;

/// Known conflict between the shared vectors and devices.md: this vector line is 22
/// characters (the spec's own multi-servo example behind a `BD1`), over the spec's
/// 20, yet the vector expects all three servos to move. It alone is run with a limit
/// that fits it; `multi_servo_vector_line_is_22_characters_and_the_spec_discards_it`
/// checks what the spec says. Pinned by its exact text so that no other over-long
/// vector line gets the same allowance.
const SPEC_CONFLICT_LINE: &str = "BD1SV1M30SV2M104SV3M25\r";

/// The boards to run a vector case on: the spec's line limit, except for a case that
/// sends the pinned conflict line.
fn config_for(lines: &[&str]) -> Sv203Config {
    if lines.contains(&SPEC_CONFLICT_LINE) {
        Sv203Config {
            max_line_chars: SPEC_CONFLICT_LINE.trim_end_matches('\r').len(),
            ..Sv203Config::default()
        }
    } else {
        Sv203Config::default()
    }
}

#[test]
fn every_vector_case_gives_its_replies_and_positions() {
    let text =
        std::fs::read_to_string(VECTORS).unwrap_or_else(|e| panic!("cannot read {VECTORS}: {e}"));
    let json: serde_json::Value = serde_json::from_str(&text).expect("sv203.json is valid JSON");
    let cases = json["cases"].as_array().expect("cases array");
    assert!(cases.len() >= 10);
    let mut checked = 0;
    let mut conflicts_seen = 0;
    for case in cases {
        let lines: Vec<&str> = case["send"]
            .as_array()
            .expect("send")
            .iter()
            .map(|l| l.as_str().expect("line"))
            .collect();
        let over_long: Vec<&str> = lines
            .iter()
            .copied()
            .filter(|l| {
                l.trim_end_matches('\r').len() > SPEC_LINE_LIMIT && *l != SPEC_CONFLICT_LINE
            })
            .collect();
        let why = case.get("why").and_then(|w| w.as_str()).unwrap_or("");
        assert!(
            over_long.is_empty() || why.contains("discarded"),
            "{over_long:?} is over the spec's {SPEC_LINE_LIMIT}-character limit, yet the case \
             does not expect it discarded; only {SPEC_CONFLICT_LINE:?} is a known conflict"
        );
        conflicts_seen += lines.iter().filter(|l| **l == SPEC_CONFLICT_LINE).count();
        let cfg = config_for(&lines);
        let mut p = Sv203Pair::new(cfg);
        let out = run(&mut p, &lines);
        let expected: String = case["replies"]
            .as_array()
            .expect("replies")
            .iter()
            .map(|r| r.as_str().expect("reply"))
            .collect();
        assert_eq!(
            String::from_utf8_lossy(&out.reply),
            expected,
            "replies of {lines:?}"
        );
        for (board, servos) in case["positions"].as_object().expect("positions") {
            for (servo, pos) in servos.as_object().expect("servo map") {
                let (b, s): (u8, u8) = (
                    board.parse().expect("board id"),
                    servo.parse().expect("servo"),
                );
                assert_eq!(
                    p.servo_position(b, s),
                    pos.as_u64().map(|v| v as u8),
                    "board {b} servo {s} after {lines:?}"
                );
            }
        }
        checked += 1;
    }
    assert_eq!(checked, cases.len());
    assert_eq!(
        conflicts_seen, 1,
        "the pinned conflict {SPEC_CONFLICT_LINE:?} should be in the vectors once: \
         if they were fixed, remove the pin"
    );
}

#[test]
fn only_the_pinned_conflict_line_runs_past_the_20_character_limit() {
    assert_eq!(
        config_for(&["BD1\r", SPEC_CONFLICT_LINE]).max_line_chars,
        22
    );
    // Any other line over the limit runs at the spec's limit, whatever the case says.
    for other in ["BD1SV1M30SV2M104SV3M26\r", "BD1SV1M10SV2M20SV3M30SV4M40\r"] {
        assert_eq!(
            config_for(&[other]).max_line_chars,
            SPEC_LINE_LIMIT,
            "{other:?}"
        );
    }
    assert_eq!(config_for(&["BD1SV3M85\r"]), Sv203Config::default());
}

#[test]
fn multi_servo_vector_line_is_22_characters_and_the_spec_discards_it() {
    let mut p = pair();
    let out = run(&mut p, &["BD1SV1M30SV2M104SV3M25\r"]);
    assert!(out.changes.is_empty());
    assert_eq!(p.stats().dropped_too_long, 1);
    let out = run(&mut p, &["SV1M30SV2M104SV3M25\r"]);
    assert!(out.changes.is_empty(), "no board is selected yet");
    let out = run(&mut p, &["BD1\r", "SV1M30SV2M104SV3M25\r"]);
    assert_eq!(
        out.changes
            .iter()
            .map(|c| (c.servo, c.position))
            .collect::<Vec<_>>(),
        vec![(1, 30), (2, 104), (3, 25)]
    );
}

#[test]
fn a_line_takes_effect_when_its_cr_arrives_at_9600_baud() {
    let mut p = pair();
    let end = send(&mut p, &["BD1SV3M85\r"], Duration::ZERO, Duration::ZERO);
    assert_eq!(end, Sv203Pair::byte_time() * 10);
    assert!(p.poll(end - Duration::from_nanos(1)).changes.is_empty());
    let out = p.poll(end);
    assert_eq!(
        out.changes,
        vec![ServoChange {
            at: end,
            board: 1,
            servo: 3,
            position: 85
        }]
    );
}

#[test]
fn a_line_starting_less_than_3_ms_after_the_last_is_dropped_and_counted() {
    let mut p = pair();
    let end = send(
        &mut p,
        &["BD1SV1M10\r", "M20\r"],
        Duration::ZERO,
        Duration::from_millis(2),
    );
    let out = p.poll(end);
    assert_eq!(out.changes.len(), 1);
    assert_eq!(p.servo_position(1, 1), Some(10));
    assert_eq!(p.stats().dropped_too_fast, 1);
    assert_eq!(p.stats().lines_accepted, 1);
    send(
        &mut p,
        &["M30\r"],
        end + Duration::from_millis(4),
        Duration::ZERO,
    );
    p.poll(end + Duration::from_secs(1));
    assert_eq!(p.servo_position(1, 1), Some(30));
}

/// Sends `BD1SV1M10` from time zero, then `M20` starting `gap` after its CR arrived;
/// returns where servo 1 ended up.
fn second_line_after(p: &mut Sv203Pair, gap: Duration) -> Option<u8> {
    let end = send(p, &["BD1SV1M10\r"], Duration::ZERO, Duration::ZERO);
    // `send` puts the first stop bit one byte time after its start: the line's start.
    let end = send(p, &["M20\r"], end + gap, Duration::ZERO);
    p.poll(end + Duration::from_secs(1));
    p.servo_position(1, 1)
}

#[test]
fn a_line_late_by_the_emulators_own_delay_is_taken_and_counted_as_a_near_miss() {
    // 0.3 ms short of the 3 ms gap: inside the default 0.5 ms slack.
    let mut p = pair();
    assert_eq!(
        second_line_after(&mut p, Duration::from_micros(2_700)),
        Some(20)
    );
    assert_eq!(p.stats().lines_accepted, 2);
    assert_eq!(p.stats().gap_near_misses, 1);
    assert_eq!(p.stats().dropped_too_fast, 0);
}

#[test]
fn a_line_short_of_the_gap_by_more_than_the_slack_is_dropped() {
    let mut p = pair();
    assert_eq!(
        second_line_after(&mut p, Duration::from_micros(2_400)),
        Some(10)
    );
    assert_eq!(p.stats().dropped_too_fast, 1);
    assert_eq!(p.stats().gap_near_misses, 0);
}

#[test]
fn with_no_slack_a_line_a_fraction_of_a_ms_short_is_dropped() {
    let mut p = Sv203Pair::new(Sv203Config {
        gap_slack_ms: 0.0,
        ..Sv203Config::default()
    });
    assert_eq!(
        second_line_after(&mut p, Duration::from_micros(2_700)),
        Some(10)
    );
    assert_eq!(p.stats().dropped_too_fast, 1);
}

#[test]
fn a_line_after_the_full_gap_is_not_a_near_miss() {
    let mut p = pair();
    assert_eq!(
        second_line_after(&mut p, Duration::from_millis(3)),
        Some(20)
    );
    assert_eq!(p.stats().gap_near_misses, 0);
    assert_eq!(p.stats().dropped_too_fast, 0);
}

#[test]
fn back_to_back_lines_lose_every_other_line() {
    let mut p = pair();
    let lines = ["BD1SV1M10\r", "M11\r", "M12\r", "M13\r"];
    let end = send(&mut p, &lines, Duration::ZERO, Duration::ZERO);
    p.poll(end);
    // M11 starts as M10's CR ends and is lost; M12 starts 4 bytes (4.2 ms) later.
    assert_eq!(p.stats().dropped_too_fast, 2);
    assert_eq!(p.servo_position(1, 1), Some(12));
}

#[test]
fn delay_command_postpones_what_follows_and_keeps_the_board_busy() {
    let mut p = pair();
    let end = send(
        &mut p,
        &["BD1SV1M40D100M50\r"],
        Duration::ZERO,
        Duration::ZERO,
    );
    let out = p.poll(end);
    assert_eq!(out.changes.len(), 1);
    assert_eq!(p.next_deadline(), Some(end + Duration::from_millis(100)));
    send(
        &mut p,
        &["M60\r"],
        end + Duration::from_millis(50),
        Duration::ZERO,
    );
    let out = p.poll(end + Duration::from_millis(100));
    assert_eq!(
        out.changes.iter().map(|c| c.position).collect::<Vec<_>>(),
        vec![50]
    );
    assert_eq!(p.stats().dropped_too_fast, 1);
}

#[test]
fn reads_answer_ram_eeprom_adc_spi_and_help() {
    let mut p = pair();
    let out = run(
        &mut p,
        &[
            "BD2WE8190 77\r",
            "RE8190\r",
            "AD1\r",
            "SI\r",
            "WR7 9\r",
            "RR7\r",
            "RR58\r",
        ],
    );
    assert_eq!(String::from_utf8_lossy(&out.reply), "77\r0\r255\r9\r128\r");
    let out = run(&mut p, &["?\r"]);
    assert!(out.reply.starts_with(b"SV203") && out.reply.ends_with(b"\r"));
}

#[test]
fn board_zero_moves_both_and_a_read_answered_twice_is_a_collision() {
    let mut p = pair();
    let out = run(&mut p, &["BD0SV2M1\r", "RR52\r"]);
    assert_eq!(out.reply, b"1\r1\r");
    assert_eq!(p.stats().read_collisions, 1);
    assert_eq!(
        (p.servo_position(1, 2), p.servo_position(2, 2)),
        (Some(1), Some(1))
    );
}

#[test]
fn pins_set_clear_and_toggle() {
    let mut p = pair();
    run(&mut p, &["BD1PS1PS3\r", "PT2PC1\r"]);
    assert_eq!(p.pins(1), Some(0b110));
    assert_eq!(p.pins(2), Some(0));
}

#[test]
fn unknown_characters_stop_the_line_and_are_counted() {
    let mut p = pair();
    run(&mut p, &["BD1SV1M99XM5\r"]);
    assert_eq!(p.servo_position(1, 1), Some(99));
    assert_eq!(p.stats().parse_errors, 1);
}

#[test]
fn relative_moves_past_the_ends_are_ignored() {
    let mut p = pair();
    run(&mut p, &["BD1SV1M250\r", "I10\r", "I-128\r"]);
    assert_eq!(p.servo_position(1, 1), Some(122));
    assert_eq!(p.stats().ignored_params, 1);
}

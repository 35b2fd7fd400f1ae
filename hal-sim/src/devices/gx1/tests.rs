use super::frame::{TICK_S, checksum};
use super::*;

const VECTORS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../spec/vectors/gx1.json");

/// An instant whose tick word is 0x1234 (the vectors' ticks).
fn at_ticks_1234() -> Duration {
    Duration::from_secs_f64(4660.5 * TICK_S)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn f3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().expect("three numbers");
    [0, 1, 2].map(|i| a[i].as_f64().expect("number"))
}

fn reading_of(case: &serde_json::Value) -> ImuReading {
    let mut r = ImuReading::default();
    if let Some(roll) = case.get("roll_deg") {
        let e = [roll, &case["pitch_deg"], &case["yaw_deg"]].map(|v| v.as_f64().expect("angle"));
        r.stab_euler_deg = e;
        r.inst_euler_deg = e;
    }
    if let Some(e) = case.get("euler_deg") {
        r.stab_euler_deg = f3(e);
    }
    if let Some(a) = case.get("accel_g") {
        r.accel_g = f3(a);
    }
    if let Some(w) = case.get("rate_rad_s") {
        r.rate_rad_s = f3(w);
    }
    if let Some(q) = case.get("q") {
        // A pure yaw quaternion: yaw = 2 atan2(q3, q0).
        let q = q.as_array().expect("q");
        let (q0, q3) = (q[0].as_f64().expect("q0"), q[3].as_f64().expect("q3"));
        r.stab_euler_deg = [0.0, 0.0, (2.0 * q3.atan2(q0)).to_degrees()];
    }
    r
}

fn send(unit: &mut Gx1, bytes: &[u8], at: Duration, r: ImuReading) -> Option<Gx1Reply> {
    let mut out = None;
    for &b in bytes {
        if let Some(reply) = unit.feed(b, at, &mut || r) {
            out = Some(reply);
        }
    }
    out
}

#[test]
fn every_vector_command_gets_its_exact_reply_bytes() {
    let text =
        std::fs::read_to_string(VECTORS).unwrap_or_else(|e| panic!("cannot read {VECTORS}: {e}"));
    let cases: Vec<serde_json::Value> =
        serde_json::from_str(&text).expect("gx1.json is a JSON array");
    let mut checked = 0;
    for case in cases.iter().filter(|c| c.get("command").is_some()) {
        let cmd: Vec<u8> = case["command"]
            .as_array()
            .expect("command")
            .iter()
            .map(|b| b.as_u64().expect("byte") as u8)
            .collect();
        let mut unit = Gx1::new(Gx1Config::default());
        let reply = send(&mut unit, &cmd, at_ticks_1234(), reading_of(case))
            .unwrap_or_else(|| panic!("no reply to {cmd:02x?}"));
        assert_eq!(
            hex(&reply.bytes),
            case["reply"].as_str().expect("reply"),
            "{}",
            case["meaning"]
        );
        checked += 1;
    }
    assert!(checked >= 17, "checked {checked}");
}

#[test]
fn checksum_example_of_the_vectors_holds() {
    let words = [0x0100, 0, 0xFF00, 0x1234];
    assert_eq!(
        frame(0x0E, &words),
        vec![0x0E, 1, 0, 0, 0, 0xFF, 0, 0x12, 0x34, 0x12, 0x42]
    );
}

#[test]
fn every_command_has_the_reply_length_of_the_spec_table() {
    let table: [(&[u8], usize); 21] = [
        (&[0x01], 23),
        (&[0x02], 23),
        (&[0x03], 23),
        (&[0x04], 13),
        (&[0x05], 13),
        (&[0x07], 7),
        (&[0x0A], 23),
        (&[0x0B], 23),
        (&[0x0C], 31),
        (&[0x0D], 11),
        (&[0x0E], 11),
        (&[0x0F, 0xC1, 0xC3, 0xC5], 5),
        (&[0x10, 0, 0x31], 7),
        (&[0x11, 0xC1, 0xC3, 0xC5], 5),
        (&[0x12], 31),
        (&[0x28, 0, 130], 7),
        (&[0x29, 0x71, 0, 200, 0, 1, 0xAA], 7),
        (&[0x31], 23),
        (&[0xF0], 5),
        (&[0xF1], 5),
        (&[0x10, 0, 0], 7),
    ];
    for (cmd, len) in table {
        let mut unit = Gx1::new(Gx1Config::default());
        let reply = send(
            &mut unit,
            cmd,
            Duration::from_millis(10),
            ImuReading::default(),
        )
        .expect("a reply");
        assert_eq!(reply.bytes.len(), len, "reply to {cmd:02x?}");
        assert_eq!(reply.bytes[0], cmd[0]);
        let words: Vec<u16> = reply.bytes[1..len - 2]
            .chunks(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(
            checksum(cmd[0], &words).to_be_bytes(),
            [reply.bytes[len - 2], reply.bytes[len - 1]]
        );
    }
}

#[test]
fn gyro_bias_capture_answers_after_the_configured_time_and_ignores_bytes_meanwhile() {
    let mut unit = Gx1::new(Gx1Config::default());
    let t0 = Duration::from_secs(1);
    assert!(send(&mut unit, &[0x06], t0, ImuReading::default()).is_none());
    assert!(
        send(
            &mut unit,
            &[0xF0],
            t0 + Duration::from_millis(100),
            ImuReading::default()
        )
        .is_none()
    );
    assert_eq!(unit.stats().ignored_while_busy, 1);
    assert!(
        unit.poll(t0 + Duration::from_millis(499), &mut ImuReading::default)
            .is_none()
    );
    let r = unit
        .poll(t0 + Duration::from_millis(500), &mut ImuReading::default)
        .expect("capture reply");
    assert!(r.bias_captured);
    assert_eq!(
        (r.bytes.len(), r.bytes[0], r.at),
        (5, 0x06, t0 + Duration::from_millis(500))
    );
}

#[test]
fn eeprom_word_44_set_to_21_switches_to_115200_after_the_reply() {
    let mut unit = Gx1::new(Gx1Config::default());
    let r = send(
        &mut unit,
        &[0x29, 0x71, 0, 44, 0, 21, 0xAA],
        Duration::from_millis(5),
        ImuReading::default(),
    )
    .expect("reply");
    assert_eq!(r.baud_after, Some(115_200));
    assert_eq!(unit.baud(), 115_200);
    let r = send(
        &mut unit,
        &[0x28, 0, 44],
        Duration::from_millis(20),
        ImuReading::default(),
    )
    .expect("reply");
    assert_eq!(&r.bytes[1..3], &[0, 21]);
}

#[test]
fn eeprom_write_with_wrong_confirmation_bytes_writes_nothing_and_gets_no_reply() {
    let mut unit = Gx1::new(Gx1Config::default());
    assert!(
        send(
            &mut unit,
            &[0x29, 0x70, 0, 44, 0, 21, 0xAA],
            Duration::ZERO,
            ImuReading::default()
        )
        .is_none()
    );
    assert_eq!(
        (unit.eeprom(44), unit.baud(), unit.stats().bad_magic),
        (0, 38400, 1)
    );
}

#[test]
fn a_written_gain_scale_changes_the_scaling_of_vectors() {
    let mut unit = Gx1::new(Gx1Config::default());
    send(
        &mut unit,
        &[0x29, 0x71, 0, 130, 0x4E, 0x20, 0xAA],
        Duration::ZERO,
        ImuReading::default(),
    );
    let r = ImuReading {
        rate_rad_s: [0.0, 0.0, 0.5],
        ..ImuReading::default()
    };
    let reply = send(&mut unit, &[0x03], Duration::from_millis(5), r).expect("reply");
    // 0.5 rad/s * 32768000 / 20000 = 819.2 -> 819.
    assert_eq!(u16::from_be_bytes([reply.bytes[17], reply.bytes[18]]), 819);
}

#[test]
fn continuous_mode_streams_at_100_hz_until_stopped() {
    let mut unit = Gx1::new(Gx1Config::default());
    send(
        &mut unit,
        &[0x29, 0x71, 0, 44, 0, 21, 0xAA],
        Duration::ZERO,
        ImuReading::default(),
    );
    let ack = send(
        &mut unit,
        &[0x10, 0, 0x31],
        Duration::from_millis(10),
        ImuReading::default(),
    )
    .expect("ack");
    assert_eq!(&ack.bytes[..3], &[0x10, 0, 0x31]);
    let mut frames = Vec::new();
    let mut t = Duration::from_millis(10);
    while t < Duration::from_millis(1010) {
        if let Some(f) = unit.poll(t, &mut ImuReading::default) {
            assert_eq!((f.bytes.len(), f.bytes[0]), (23, 0x31));
            frames.push(f.at);
        }
        t += Duration::from_micros(500);
    }
    assert!(
        (99..=101).contains(&frames.len()),
        "{} frames in 1 s",
        frames.len()
    );
    send(&mut unit, &[0x10, 0, 0], t, ImuReading::default()).expect("stop ack");
    assert_eq!(unit.continuous(), None);
    assert!(
        unit.poll(t + Duration::from_secs(1), &mut ImuReading::default)
            .is_none()
    );
}

#[test]
fn unknown_command_bytes_get_no_reply_and_are_counted() {
    let mut unit = Gx1::new(Gx1Config::default());
    for b in [0x00, 0x08, 0x30, 0x55, 0xFF] {
        assert!(send(&mut unit, &[b], Duration::ZERO, ImuReading::default()).is_none());
    }
    assert_eq!(unit.stats().unknown_commands, 5);
}

#[test]
fn an_incomplete_command_is_discarded_after_the_timeout() {
    let mut unit = Gx1::new(Gx1Config::default());
    assert!(send(&mut unit, &[0x28, 0], Duration::ZERO, ImuReading::default()).is_none());
    let r = send(
        &mut unit,
        &[0xF1],
        Duration::from_millis(200),
        ImuReading::default(),
    )
    .expect("serial reply");
    assert_eq!(r.bytes, vec![0xF1, 0x04, 0xD2, 0x05, 0xC3]);
    assert_eq!(unit.stats().partial_discarded, 1);
}

#[test]
fn tare_makes_the_current_yaw_read_zero_and_remove_tare_undoes_it() {
    let mut unit = Gx1::new(Gx1Config::default());
    let r = ImuReading {
        stab_euler_deg: [0.0, 0.0, 30.0],
        ..ImuReading::default()
    };
    send(&mut unit, &[0x0F, 0xC1, 0xC3, 0xC5], Duration::ZERO, r).expect("tare reply");
    let e = send(&mut unit, &[0x0E], Duration::from_millis(5), r).expect("euler");
    assert_eq!(&e.bytes[5..7], &[0, 0]);
    send(
        &mut unit,
        &[0x11, 0xC1, 0xC3, 0xC5],
        Duration::from_millis(10),
        r,
    )
    .expect("remove tare reply");
    let e = send(&mut unit, &[0x0E], Duration::from_millis(15), r).expect("euler");
    assert_eq!(
        u16::from_be_bytes([e.bytes[5], e.bytes[6]]),
        euler_word(30.0)
    );
}

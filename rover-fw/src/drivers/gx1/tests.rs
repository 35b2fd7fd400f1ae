//! The 3DM-GX1 driver against `spec/vectors/gx1.json` on an in-memory line.

use super::*;
use crate::drivers::mock::{MockDelay, MockSerial};
use crate::drivers::vectors;

/// (command bytes, reply bytes) of every vector that has a command.
fn vector_replies() -> Vec<(Vec<u8>, Vec<u8>)> {
    vectors::load("gx1.json")
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c.get("command").is_some())
        .map(|c| {
            let command = c["command"]
                .as_array()
                .unwrap()
                .iter()
                .map(|b| b.as_u64().unwrap() as u8)
                .collect();
            (command, vectors::hex(c["reply"].as_str().unwrap()))
        })
        .collect()
}

fn vector_case(meaning_part: &str, command: u8) -> serde_json::Value {
    vectors::load("gx1.json")
        .as_array()
        .unwrap()
        .iter()
        .find(|c| {
            c["command"][0].as_u64() == Some(u64::from(command))
                && c["meaning"]
                    .as_str()
                    .is_some_and(|m| m.contains(meaning_part))
        })
        .cloned()
        .unwrap_or_else(|| panic!("no vector for 0x{command:02x} {meaning_part}"))
}

/// A unit that answers every command with the first vector reply for those bytes.
fn unit_from_vectors(pick: impl Fn(&[u8]) -> bool + Send + 'static) -> Gx1<MockSerial, MockDelay> {
    let replies = vector_replies();
    let serial = MockSerial::with_responder(move |written| {
        replies
            .iter()
            .find(|(command, _)| command.as_slice() == written && pick(command))
            .map(|(_, reply)| reply.clone())
            .unwrap_or_default()
    });
    Gx1::new(serial, MockDelay::default(), Gx1Config::default())
}

#[test]
fn gains_firmware_and_serial_number_decode_from_the_vector_replies() {
    let mut imu = unit_from_vectors(|_| true);
    assert_eq!(
        imu.read_gains().unwrap(),
        GainScales {
            gyro: 10_000,
            accel: 8_500,
            mag: 2_000
        }
    );
    assert_eq!(imu.firmware_version().unwrap().to_string(), "3.1.03");
    assert_eq!(imu.serial_number().unwrap(), 1234);
    let (serial, _) = imu.release();
    assert_eq!(
        serial.written,
        [0x28, 0, 130, 0x28, 0, 230, 0x28, 0, 232, 0xF0, 0xF1]
    );
}

#[test]
fn a_gain_scale_of_zero_in_eeprom_is_refused_and_the_gains_in_use_stay() {
    // A unit whose accelerometer gain word (230) reads 0; the others read 1000.
    let serial = MockSerial::with_responder(|written| match written {
        [cmd::READ_EEPROM, hi, lo] => {
            let value: u16 = if u16::from_be_bytes([*hi, *lo]) == EEPROM_GAIN_ACCEL {
                0
            } else {
                1000
            };
            let mut reply = vec![cmd::READ_EEPROM];
            reply.extend_from_slice(&value.to_be_bytes());
            reply.extend_from_slice(&[0x12, 0x34]);
            let sum = checksum(&reply);
            reply.extend_from_slice(&sum.to_be_bytes());
            reply
        }
        _ => Vec::new(),
    });
    let mut imu = Gx1::new(serial, MockDelay::default(), Gx1Config::default());
    let err = imu.read_gains().unwrap_err();
    assert_eq!(err, Gx1Error::ZeroGain { address: 230 });
    assert!(err.to_string().contains("word 230"), "{err}");
    assert_eq!(imu.gains(), GainScales::default());
}

#[test]
fn euler_angles_match_the_vector_within_one_count() {
    let replies = vector_replies();
    for (command, reply) in replies
        .iter()
        .filter(|(c, _)| c[0] == cmd::INST_EULER || c[0] == cmd::STAB_EULER)
    {
        let wanted = reply.clone();
        let mut imu = Gx1::new(
            MockSerial::with_responder(move |_| wanted.clone()),
            MockDelay::default(),
            Gx1Config::default(),
        );
        let (euler, stamp) = imu.euler(command[0] == cmd::STAB_EULER).unwrap();
        let case = vectors::load("gx1.json")
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["reply"].as_str() == Some(&hex_of(reply)))
            .cloned()
            .unwrap();
        let near = |got: f64, deg: &serde_json::Value| {
            (got - deg.as_f64().unwrap().to_radians()).abs() <= Euler::resolution()
        };
        assert!(
            near(euler.roll, &case["roll_deg"]),
            "{case}: roll {}",
            euler.roll
        );
        assert!(
            near(euler.pitch, &case["pitch_deg"]),
            "{case}: pitch {}",
            euler.pitch
        );
        assert!(
            near(euler.yaw, &case["yaw_deg"]),
            "{case}: yaw {}",
            euler.yaw
        );
        assert_eq!(stamp.ticks, 0x1234);
    }
}

fn hex_of(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn the_rover_stream_record_decodes_to_si_units_within_the_scale_resolution() {
    let case = vector_case("stab. Euler", cmd::EULER_ACCEL_RATE);
    let mut imu = unit_from_vectors(|_| true);
    imu.read_gains().unwrap();
    let r = imu.euler_accel_rate().unwrap();
    let gains = imu.gains();
    for (i, got) in [r.euler.roll, r.euler.pitch, r.euler.yaw]
        .into_iter()
        .enumerate()
    {
        let want = case["euler_deg"][i].as_f64().unwrap().to_radians();
        assert!(
            (got - want).abs() <= Euler::resolution(),
            "euler {i}: {got} vs {want}"
        );
    }
    for i in 0..3 {
        let accel = case["accel_g"][i].as_f64().unwrap() * STANDARD_GRAVITY;
        assert!(
            (r.accel_mps2[i] - accel).abs() <= gains.accel_resolution(),
            "accel {i}"
        );
        let rate = case["rate_rad_s"][i].as_f64().unwrap();
        assert!(
            (r.rate_rad_s[i] - rate).abs() <= gains.rate_resolution(),
            "rate {i}"
        );
    }
    assert!((r.stamp.time_s - 4660.0 * 0.006_553_6).abs() < 1e-9);
}

#[test]
fn the_stabilised_quaternion_decodes_at_one_part_in_8192() {
    let case = vector_case("quaternion", cmd::STAB_QUATERNION);
    let mut imu = unit_from_vectors(|_| true);
    let (q, _) = imu.quaternion(true).unwrap();
    for (i, got) in q.iter().enumerate() {
        let want = case["q"][i].as_f64().unwrap();
        assert!((got - want).abs() <= 1.0 / 8192.0, "q{i}: {got} vs {want}");
    }
}

#[test]
fn tare_and_eeprom_write_send_their_guard_bytes() {
    let serial = MockSerial::with_responder(|written| {
        let mut reply = vec![written[0], 0x00, 0x15];
        if written[0] == cmd::WRITE_EEPROM || written[0] == cmd::READ_EEPROM {
            reply.extend_from_slice(&[0x12, 0x34]);
        }
        let sum = checksum(&reply);
        reply.extend_from_slice(&sum.to_be_bytes());
        reply
    });
    let mut imu = Gx1::new(serial, MockDelay::default(), Gx1Config::default());
    imu.tare().unwrap();
    imu.remove_tare().unwrap();
    assert_eq!(imu.write_eeprom(EEPROM_BAUD, BAUD_CODE_115200), Ok(21));
    assert_eq!(imu.switch_to_115200(), Ok(FirmwareVersion(0x15)));
    let (serial, _) = imu.release();
    assert_eq!(
        &serial.written[..22],
        &[
            0x0F, 0xC1, 0xC3, 0xC5, 0x11, 0xC1, 0xC3, 0xC5, 0x29, 0x71, 0, 44, 0, 21, 0xAA, 0x29,
            0x71, 0, 44, 0, 21, 0xAA
        ]
    );
    // The reply to the write still came at the old rate; only then does the line switch.
    assert_eq!(serial.bauds, [FAST_BAUD]);
}

#[test]
fn a_silent_unit_gives_a_timeout_error_naming_the_command() {
    let mut imu = Gx1::new(
        MockSerial::default(),
        MockDelay::default(),
        Gx1Config::default(),
    );
    assert_eq!(
        imu.firmware_version(),
        Err(Gx1Error::Timeout {
            command: 0xF0,
            timeout_ms: 100
        })
    );
    let (_, delay) = imu.release();
    assert_eq!(delay.total_us(), 100_000);
}

#[test]
fn bytes_that_are_not_a_command_are_refused_before_they_are_sent() {
    let mut imu = Gx1::new(
        MockSerial::default(),
        MockDelay::default(),
        Gx1Config::default(),
    );
    assert_eq!(imu.request(&[0x55]), Err(Gx1Error::UnknownCommand(0x55)));
    assert!(imu.release().0.written.is_empty());
}

/// A unit that streams 0x31 frames, with stale stream bytes before each ack.
fn streaming_unit() -> MockSerial {
    let frame = vector_case("stab. Euler", cmd::EULER_ACCEL_RATE);
    let frame = vectors::hex(frame["reply"].as_str().unwrap());
    MockSerial::with_responder(move |written| match written {
        [0x10, 0x00, 0x00] => {
            let mut out = frame[5..].to_vec();
            out.extend(ack(0));
            out
        }
        [0x10, 0x00, command] => {
            let mut out = ack(*command);
            for _ in 0..5 {
                out.extend_from_slice(&frame);
            }
            out
        }
        _ => Vec::new(),
    })
}

fn ack(command: u8) -> Vec<u8> {
    let mut out = vec![0x10, 0x00, command, 0x12, 0x34];
    let sum = checksum(&out);
    out.extend_from_slice(&sum.to_be_bytes());
    out
}

#[test]
fn continuous_mode_starts_after_a_robust_stop_and_streams_frames() {
    let mut imu = Gx1::new(streaming_unit(), MockDelay::default(), Gx1Config::default());
    imu.start_continuous(cmd::EULER_ACCEL_RATE).unwrap();
    for _ in 0..5 {
        let r = imu.next_euler_accel_rate().unwrap();
        assert_eq!(r.stamp.ticks, 0x1234);
    }
    assert_eq!(imu.stream_stats().frames, 5);
    assert!(matches!(imu.next_frame(), Err(Gx1Error::Timeout { .. })));
    imu.stop_continuous().unwrap();
    let (serial, delay) = imu.release();
    assert_eq!(
        serial.written,
        [
            0x10, 0, 0, 0x10, 0, 0, 0x10, 0, 0x31, 0x10, 0, 0, 0x10, 0, 0
        ]
    );
    // Each stop waits for the stream to run out before flushing.
    assert!(delay.total_us() >= 2 * 30_000);
}

#[test]
fn reading_a_stream_that_was_never_started_is_an_error() {
    let mut imu = Gx1::new(
        MockSerial::default(),
        MockDelay::default(),
        Gx1Config::default(),
    );
    assert_eq!(imu.next_frame(), Err(Gx1Error::NotStreaming));
}

/// Simulated time shared by [`NoiseLine`] and [`NoiseDelay`], ns.
type SimClock = std::sync::Arc<std::sync::atomic::AtomicU64>;

/// A line on which something other than a 3DM-GX1 sends pseudo-random bytes
/// without pause: every read returns a byte at once and costs one byte time at
/// 38400 baud on the shared clock. Some bytes equal the expected header, so the
/// reader keeps assembling candidate frames that fail their checksum.
struct NoiseLine {
    clock: SimClock,
    state: u32,
    written: Vec<u8>,
    /// Clock reading at the last flush, when the last command went out, ns.
    flushed_at_ns: u64,
}

/// One character of 10 bits at 38400 baud, ns.
const NOISE_BYTE_NS: u64 = 10 * 1_000_000_000 / 38_400;

impl NoiseLine {
    fn new(clock: SimClock) -> Self {
        Self {
            clock,
            state: 0x1234_5678,
            written: Vec::new(),
            flushed_at_ns: 0,
        }
    }
}

impl embedded_hal_nb::serial::ErrorType for NoiseLine {
    type Error = crate::drivers::mock::MockError;
}

impl Read<u8> for NoiseLine {
    fn read(&mut self) -> nb::Result<u8, Self::Error> {
        use std::sync::atomic::Ordering;
        self.clock.fetch_add(NOISE_BYTE_NS, Ordering::Relaxed);
        // A small LCG: repeatable garbage with every byte value in it.
        self.state = self
            .state
            .wrapping_mul(1_664_525)
            .wrapping_add(1_013_904_223);
        Ok((self.state >> 24) as u8)
    }
}

impl Write<u8> for NoiseLine {
    fn write(&mut self, word: u8) -> nb::Result<(), Self::Error> {
        self.written.push(word);
        Ok(())
    }

    fn flush(&mut self) -> nb::Result<(), Self::Error> {
        self.flushed_at_ns = self.clock.load(std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }
}

/// A delay that advances the shared clock.
struct NoiseDelay(SimClock);

impl DelayNs for NoiseDelay {
    fn delay_ns(&mut self, ns: u32) {
        self.0
            .fetch_add(u64::from(ns), std::sync::atomic::Ordering::Relaxed);
    }
}

fn noisy_unit() -> (Gx1<NoiseLine, NoiseDelay>, SimClock) {
    let clock = SimClock::default();
    let imu = Gx1::new(
        NoiseLine::new(clock.clone()),
        NoiseDelay(clock.clone()),
        Gx1Config::default(),
    );
    (imu, clock)
}

fn elapsed_us(clock: &SimClock) -> u64 {
    clock.load(std::sync::atomic::Ordering::Relaxed) / 1000
}

/// Time since the driver last sent a command, µs.
fn since_sent_us(imu: &mut Gx1<NoiseLine, NoiseDelay>, clock: &SimClock) -> u64 {
    elapsed_us(clock) - imu.serial_mut().flushed_at_ns / 1000
}

#[test]
fn a_polled_read_on_a_line_of_endless_garbage_gives_up_within_its_timeout() {
    let (mut imu, clock) = noisy_unit();
    let timeout_us = u64::from(Gx1Config::default().reply_timeout_us);
    let err = imu.euler_accel_rate().unwrap_err();
    assert_eq!(
        err,
        Gx1Error::NoFrame {
            command: cmd::EULER_ACCEL_RATE,
            bytes: 8 * 31
        }
    );
    assert!(err.to_string().contains("another device"), "{err}");
    // The drain before the command is bounded by its own byte limit; the wait
    // for the reply, which used to run for as long as bytes came, is inside
    // the reply timeout.
    let waited = since_sent_us(&mut imu, &clock);
    assert!(waited <= timeout_us, "reply wait took {waited} µs");
    assert!(imu.reply_stats().lost_bytes > 0);
}

#[test]
fn a_stream_read_on_a_line_of_endless_garbage_gives_up_within_its_timeout() {
    let (mut imu, clock) = noisy_unit();
    imu.stream = FrameReader::new(cmd::EULER_ACCEL_RATE);
    let timeout_us = u64::from(Gx1Config::default().reply_timeout_us);
    for _ in 0..3 {
        let started = elapsed_us(&clock);
        assert_eq!(
            imu.next_frame(),
            Err(Gx1Error::NoFrame {
                command: cmd::EULER_ACCEL_RATE,
                bytes: 8 * 31
            })
        );
        let spent = elapsed_us(&clock) - started;
        assert!(spent <= timeout_us, "next_frame took {spent} µs");
    }
    assert!(
        imu.stream_stats().bad_checksums > 0,
        "no lookalike frame was tried"
    );
}

#[test]
fn waiting_for_the_continuous_ack_on_a_line_of_endless_garbage_gives_up_within_its_timeout() {
    let (mut imu, clock) = noisy_unit();
    let timeout_us = u64::from(Gx1Config::default().reply_timeout_us);
    let err = imu.start_continuous(cmd::EULER_ACCEL_RATE).unwrap_err();
    assert_eq!(
        err,
        Gx1Error::NoFrame {
            command: cmd::CONTINUOUS,
            bytes: 8 * 31
        }
    );
    // The second stop of the robust stop went out; its ack wait gave up in time.
    let waited = since_sent_us(&mut imu, &clock);
    assert!(waited <= timeout_us, "ack wait took {waited} µs");
    assert_eq!(imu.release().0.written, [0x10, 0, 0, 0x10, 0, 0]);
}

//! The 3DM-GX1 stream reader and driver (`rover_fw::drivers::gx1`).
//!
//! Arbitrary bytes go through the resynchronising frame reader of every command
//! that has a reply: each frame it delivers has that command's header and length
//! and a right checksum, and every byte fed is in a frame, counted lost, or still
//! buffered. The same bytes then answer the driver's requests on a mock line: no
//! call may panic, and none may wait longer than its timeouts allow.

use rover_fw::drivers::gx1::{FrameReader, Gx1, Gx1Config, checksum_ok, cmd, reply_len};
use rover_fw::drivers::mock::{MockDelay, MockSerial};

/// Longest simulated wait one driver call of this target may take, µs: the
/// gyro-bias capture's timeout plus the longest reply timeouts of a robust stop.
const MAX_CALL_WAIT_US: u64 = 20_000_000;

/// Arbitrary bytes as what the unit sends.
pub fn gx1_stream(data: &[u8]) {
    for command in 0..=u8::MAX {
        if let Some(reader) = FrameReader::new(command) {
            check_reader(reader, data);
        }
    }
    if let Some((&op, reply)) = data.split_first() {
        drive(op, reply);
    }
}

fn check_reader(mut reader: FrameReader, data: &[u8]) {
    let command = reader.command();
    let len = reply_len(command).expect("a reader exists only for a command with a reply");
    let mut frames = 0u64;
    for &byte in data {
        if let Some(frame) = reader.push(byte) {
            frames += 1;
            let bytes = frame.as_bytes();
            assert_eq!(frame.header(), command);
            assert_eq!(bytes.len(), len, "frame {bytes:02x?}");
            assert!(checksum_ok(bytes), "bad checksum delivered: {bytes:02x?}");
        }
    }
    let stats = reader.stats();
    assert_eq!(stats.frames, frames);
    assert!(reader.buffered() < len);
    assert_eq!(
        stats.frames * len as u64 + stats.lost_bytes + reader.buffered() as u64,
        data.len() as u64,
        "bytes unaccounted for, command {command:#04x}: {stats:?}"
    );
}

/// One driver call chosen by `op`, the line answering every request with `reply`.
fn drive(op: u8, reply: &[u8]) {
    let reply = reply.to_vec();
    let serial = MockSerial::with_responder(move |_| reply.clone());
    let mut gx1 = Gx1::new(serial, MockDelay::default(), Gx1Config::default());
    let stabilised = op & 0x80 != 0;
    match op & 0x0F {
        0 => {
            let _ = gx1.read_gains();
        }
        1 => {
            let _ = gx1.firmware_version();
        }
        2 => {
            let _ = gx1.serial_number();
        }
        3 => {
            let _ = gx1.raw_sensors();
        }
        4 => {
            let _ = gx1.vectors(stabilised);
        }
        5 => {
            let _ = gx1.quaternion(stabilised);
        }
        6 => {
            let _ = gx1.temperature();
        }
        7 => {
            let _ = gx1.orientation_matrix(stabilised);
        }
        8 => {
            let _ = gx1.quaternion_vectors(stabilised);
        }
        9 => {
            let _ = gx1.euler(stabilised);
        }
        10 => {
            let _ = gx1.euler_accel_rate();
        }
        11 => {
            let _ = gx1.tare();
        }
        12 => {
            let _ = gx1.read_eeprom(u16::from(op));
        }
        13 => {
            let _ = gx1.capture_gyro_bias();
        }
        14 => {
            if gx1.start_continuous(cmd::EULER_ACCEL_RATE).is_ok() {
                for _ in 0..4 {
                    let _ = gx1.next_euler_accel_rate();
                }
                let _ = gx1.stop_continuous();
            }
        }
        _ => {
            let _ = gx1.switch_to_115200();
        }
    }
    let (_, delay) = gx1.release();
    assert!(
        delay.total_us() <= MAX_CALL_WAIT_US,
        "call {op:#04x} waited {} µs",
        delay.total_us()
    );
}

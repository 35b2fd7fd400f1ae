//! Pacing and fault injection on the serial lines, seen through `serialport`.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use hal_sim::{Device, Faults, Simulator, StartOptions, World, checksum};

fn start(name: &str, world: World) -> Simulator {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("hal-sim-s-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    Simulator::start(StartOptions {
        dir,
        world,
        seed: 11,
    })
    .expect("simulator starts")
}

fn open(path: &std::path::Path, baud: u32) -> Box<dyn serialport::SerialPort> {
    serialport::new(path.to_string_lossy(), baud)
        .timeout(Duration::from_millis(100))
        .open()
        .expect("open pty")
}

fn read_for(port: &mut dyn serialport::SerialPort, n: usize, within: Duration) -> Vec<u8> {
    let deadline = Instant::now() + within;
    let mut out = Vec::new();
    let mut buf = [0u8; 256];
    while out.len() < n && Instant::now() < deadline {
        match port.read(&mut buf[..(n - out.len()).min(256)]) {
            Ok(k) => out.extend_from_slice(&buf[..k]),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => panic!("read: {e}"),
        }
    }
    out
}

#[test]
fn a_23_byte_gx1_reply_takes_its_wire_time_at_38400_and_at_115200() {
    let sim = start("gx1-pace", World::default());
    let mut port = open(&sim.paths().gx1, 38400);
    let t = Instant::now();
    port.write_all(&[0x31]).expect("write");
    assert_eq!(
        read_for(port.as_mut(), 23, Duration::from_secs(2)).len(),
        23
    );
    // 1 byte in and 23 out, 10 bits each, at 38400 baud: 6.25 ms.
    assert!(
        t.elapsed() >= Duration::from_micros(6_250),
        "{:?}",
        t.elapsed()
    );
    port.write_all(&[0x29, 0x71, 0, 44, 0, 21, 0xAA])
        .expect("write");
    assert_eq!(read_for(port.as_mut(), 7, Duration::from_secs(2)).len(), 7);
    port.set_baud_rate(115_200).expect("baud");
    let t = Instant::now();
    port.write_all(&[0x31]).expect("write");
    assert_eq!(
        read_for(port.as_mut(), 23, Duration::from_secs(2)).len(),
        23
    );
    let fast = t.elapsed();
    assert!(fast >= Duration::from_micros(2_080), "{fast:?}");
}

#[test]
fn corrupted_gx1_bytes_break_checksums_and_are_counted() {
    let sim = start("gx1-corrupt", World::default());
    let mut port = open(&sim.paths().gx1, 38400);
    port.write_all(&[0x10, 0, 0x0E])
        .expect("start continuous 0x0E");
    assert_eq!(read_for(port.as_mut(), 7, Duration::from_secs(2)).len(), 7);
    sim.set_fault(
        Device::Gx1,
        Faults {
            corrupt_rate: 0.05,
            ..Faults::default()
        },
    );
    std::thread::sleep(Duration::from_millis(30));
    port.clear(serialport::ClearBuffer::Input).expect("flush");
    let bytes = read_for(port.as_mut(), 11 * 60, Duration::from_secs(3));
    sim.set_fault(Device::Gx1, Faults::default());
    // Count frames whose checksum fails, hunting for the header as a driver would.
    let (mut good, mut bad, mut i) = (0, 0, 0);
    while i + 11 <= bytes.len() {
        if bytes[i] != 0x0E {
            i += 1;
            continue;
        }
        let f = &bytes[i..i + 11];
        let words: Vec<u16> = f[1..9]
            .chunks(2)
            .map(|w| u16::from_be_bytes([w[0], w[1]]))
            .collect();
        if checksum(0x0E, &words).to_be_bytes() == [f[9], f[10]] {
            good += 1;
            i += 11;
        } else {
            bad += 1;
            i += 1;
        }
    }
    assert!(good > 20 && bad > 3, "good {good}, bad {bad}");
    assert!(
        sim.gx1_stats().bytes_corrupted > 10,
        "{:?}",
        sim.gx1_stats()
    );
}

#[test]
fn dropped_sv203_bytes_spoil_lines_and_are_counted() {
    let world = World {
        faults: hal_sim::WorldFaults {
            sv203: Faults {
                drop_rate: 0.5,
                ..Faults::default()
            },
            ..Default::default()
        },
        ..World::default()
    };
    let sim = start("sv203-drop", world);
    let mut port = open(&sim.paths().sv203, 9600);
    for i in 0..10u8 {
        port.write_all(format!("BD1SV1M{}\r", 100 + i).as_bytes())
            .expect("write");
        std::thread::sleep(Duration::from_millis(15));
    }
    std::thread::sleep(Duration::from_millis(50));
    let stats = sim.sv203_stats();
    assert!(stats.bytes_dropped > 20, "{stats:?}");
    assert!(
        sim.servo_events().len() < 10,
        "every line survived a 50 % byte loss"
    );
}

#[test]
fn a_world_file_sets_the_gx1_serial_number() {
    let world = World::from_toml_str("[gx1]\nserial_number = 4321\n").expect("world");
    let sim = start("gx1-serial", world);
    let mut port = open(&sim.paths().gx1, 38400);
    port.write_all(&[0xF1]).expect("write");
    let reply = read_for(port.as_mut(), 5, Duration::from_secs(2));
    assert_eq!(&reply[..3], &[0xF1, 0x10, 0xE1]);
}

#[test]
fn a_host_at_the_wrong_baud_rate_reads_garbage_and_the_bytes_are_counted() {
    let sim = start("gx1-wrong-baud", World::default());
    let mut port = open(&sim.paths().gx1, 9600);
    port.write_all(&[0xF1]).expect("write");
    std::thread::sleep(Duration::from_millis(50));
    let got = read_for(port.as_mut(), 5, Duration::from_millis(300));
    assert_ne!(got, vec![0xF1, 0x04, 0xD2, 0x05, 0xC3]);
    assert!(
        sim.gx1_stats().baud_mismatch_bytes >= 1,
        "{:?}",
        sim.gx1_stats()
    );
    port.set_baud_rate(38400).expect("baud");
    port.clear(serialport::ClearBuffer::Input).expect("flush");
    port.write_all(&[0xF1]).expect("write");
    assert_eq!(
        read_for(port.as_mut(), 5, Duration::from_secs(2)),
        vec![0xF1, 0x04, 0xD2, 0x05, 0xC3]
    );
}

#[test]
fn a_servo_event_cursor_returns_only_the_changes_since_the_last_call() {
    let sim = start("sv203-cursor", World::default());
    let mut port = open(&sim.paths().sv203, 9600);
    let wait_for = |cursor: u64| {
        let deadline = Instant::now() + Duration::from_secs(2);
        loop {
            let (events, next) = sim.servo_events_since(cursor);
            if !events.is_empty() {
                return (events, next);
            }
            assert!(Instant::now() < deadline, "no servo event after {cursor}");
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    port.write_all(b"BD1SV1M90SV2M91\r").expect("write");
    let (first, cursor) = wait_for(0);
    assert_eq!(
        first
            .iter()
            .map(|e| (e.servo, e.position))
            .collect::<Vec<_>>(),
        [(1, 90), (2, 91)]
    );
    assert_eq!(cursor, 2);
    std::thread::sleep(Duration::from_millis(10));
    port.write_all(b"BD1SV3M92\r").expect("write");
    let (second, cursor) = wait_for(cursor);
    assert_eq!(
        second
            .iter()
            .map(|e| (e.servo, e.position))
            .collect::<Vec<_>>(),
        [(3, 92)]
    );
    assert_eq!(cursor, 3);
    assert_eq!(sim.servo_events().len(), 3);
    assert_eq!(sim.servo_events_dropped(), 0);
}

/// The timer ticks of the first 0x31 frame in `bytes` whose checksum holds, hunting
/// for the header byte as a driver does after opening mid-stream.
fn first_0x31_ticks(bytes: &[u8]) -> Option<u16> {
    bytes.windows(23).find_map(|f| {
        let words: Vec<u16> = f[1..21]
            .chunks(2)
            .map(|w| u16::from_be_bytes([w[0], w[1]]))
            .collect();
        (f[0] == 0x31 && checksum(0x31, &words).to_be_bytes() == [f[21], f[22]]).then(|| words[9])
    })
}

#[test]
fn a_gx1_port_reopened_after_a_second_reads_fresh_frames_not_what_was_sent_while_closed() {
    /// 3DM-GX1 timer tick (devices.md §2).
    const TICK_S: f64 = 0.0065536;
    let sim = start("gx1-reopen", World::default());
    let mut port = open(&sim.paths().gx1, 38400);
    port.write_all(&[0x10, 0, 0x31])
        .expect("start continuous 0x31");
    let streaming = read_for(port.as_mut(), 7 + 23 * 10, Duration::from_secs(2));
    assert_eq!(streaming.len(), 7 + 23 * 10, "the unit streams");
    // The firmware stops reading and closes the port (a restart); the unit streams on.
    drop(port);
    std::thread::sleep(Duration::from_secs(1));
    let mut port = open(&sim.paths().gx1, 38400);
    let first = read_for(port.as_mut(), 23 * 3, Duration::from_secs(2));
    let now_ticks = (sim.truth().t_s / TICK_S) as u64 as u16;
    let ticks = first_0x31_ticks(&first).expect("a whole 0x31 frame after reopening");
    // Signed, so a frame stamped a step after the physics clock reads as fresh too.
    let age_ticks = now_ticks.wrapping_sub(ticks) as i16;
    assert!(
        age_ticks.abs() <= 15,
        "the first frame after reopening is {:.0} ms old",
        f64::from(age_ticks) * TICK_S * 1000.0
    );
}

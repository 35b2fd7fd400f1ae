//! hal-sim's ptys opened with the `serialport` crate exactly as a driver opens a
//! real port: baud rate set, reads with timeouts.

use std::io::{Read, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use hal_sim::{Device, Faults, Simulator, StartOptions, World, checksum};

fn start(name: &str) -> Simulator {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("hal-sim-it-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    Simulator::start(StartOptions {
        dir,
        world: World::default(),
        seed: 7,
    })
    .expect("simulator starts")
}

fn open(path: &std::path::Path, baud: u32) -> Box<dyn serialport::SerialPort> {
    serialport::new(path.to_string_lossy(), baud)
        .timeout(Duration::from_millis(200))
        .open()
        .unwrap_or_else(|e| panic!("open {}: {e}", path.display()))
}

/// Reads exactly `n` bytes or fails after `within`.
fn read_n(port: &mut dyn serialport::SerialPort, n: usize, within: Duration) -> Vec<u8> {
    let deadline = Instant::now() + within;
    let mut out = vec![0u8; n];
    let mut have = 0;
    while have < n {
        assert!(
            Instant::now() < deadline,
            "only {have} of {n} bytes: {:02x?}",
            &out[..have]
        );
        match port.read(&mut out[have..]) {
            Ok(k) => have += k,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => panic!("read: {e}"),
        }
    }
    out
}

/// Waits until `cond` holds, for at most two seconds (the machine may be loaded).
fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(2);
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting until {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn sv203_line_moves_a_servo_when_the_last_byte_would_arrive_at_9600_baud() {
    let sim = start("sv203-pace");
    let mut port = open(&sim.paths().sv203, 9600);
    let sent = Instant::now();
    port.write_all(b"BD1SV3M85\r").expect("write");
    wait_until("the line took effect", || !sim.servo_events().is_empty());
    let events = sim.servo_events();
    assert_eq!(events.len(), 1, "{events:?}");
    assert_eq!(
        (events[0].board, events[0].servo, events[0].position),
        (1, 3, 85)
    );
    // Ten bytes at 9600 baud take 10.4 ms on the wire.
    let latency = events[0].at.duration_since(sent);
    assert!(
        latency >= Duration::from_micros(10_400),
        "took effect after {latency:?}"
    );
    assert_eq!(sim.servo_position(1, 3), Some(85));
}

#[test]
fn sv203_read_answers_in_decimal_with_cr_and_reopening_the_port_works() {
    let sim = start("sv203-read");
    {
        let mut port = open(&sim.paths().sv203, 9600);
        port.write_all(b"BD1SV1M77\r").expect("write");
        // The board takes a line 3 ms after the last one took effect: wait for the
        // effect, then keep three times that gap, however late this thread runs.
        wait_until("the servo line took effect", || {
            sim.servo_position(1, 1) == Some(77)
        });
        std::thread::sleep(Duration::from_millis(10));
        port.write_all(b"RR51\r").expect("write");
        assert_eq!(read_n(port.as_mut(), 3, Duration::from_secs(2)), b"77\r");
    }
    let mut port = open(&sim.paths().sv203, 9600);
    port.write_all(b"BD2RR51\r").expect("write");
    assert_eq!(read_n(port.as_mut(), 4, Duration::from_secs(2)), b"128\r");
}

#[test]
fn sv203_lines_written_faster_than_the_wire_build_up_latency_and_drops() {
    let sim = start("sv203-burst");
    let mut port = open(&sim.paths().sv203, 9600);
    // Twenty 11-byte lines at once: 229 ms of wire time, no idle gap between lines,
    // so every other line arrives while the board is still busy.
    let burst: Vec<u8> = (0..20)
        .flat_map(|i| format!("BD1SV1M{:03}\r", 100 + i).into_bytes())
        .collect();
    let sent = Instant::now();
    port.write_all(&burst).expect("write");
    wait_until("all 20 lines arrived", || {
        let s = sim.sv203_stats();
        s.lines_accepted + s.dropped_too_fast == 20
    });
    let stats = sim.sv203_stats();
    assert_eq!(
        stats.lines_accepted + stats.dropped_too_fast,
        20,
        "{stats:?}"
    );
    assert!(stats.dropped_too_fast >= 9, "{stats:?}");
    let last = sim
        .servo_events()
        .last()
        .copied()
        .expect("some line took effect");
    assert!(
        last.at.duration_since(sent) >= Duration::from_millis(170),
        "last took effect after {:?}",
        last.at.duration_since(sent)
    );
}

#[test]
fn gx1_answers_polls_switches_to_115200_and_streams_at_100_hz() {
    let sim = start("gx1");
    let mut port = open(&sim.paths().gx1, 38400);
    port.write_all(&[0xF1]).expect("write");
    assert_eq!(
        read_n(port.as_mut(), 5, Duration::from_secs(2)),
        vec![0xF1, 0x04, 0xD2, 0x05, 0xC3]
    );
    port.write_all(&[0x29, 0x71, 0x00, 44, 0x00, 21, 0xAA])
        .expect("write");
    let reply = read_n(port.as_mut(), 7, Duration::from_secs(2));
    assert_eq!(&reply[..3], &[0x29, 0x00, 21]);
    port.set_baud_rate(115_200).expect("baud");
    port.write_all(&[0x10, 0x00, 0x31]).expect("write");
    let ack = read_n(port.as_mut(), 7, Duration::from_secs(2));
    assert_eq!(&ack[..3], &[0x10, 0x00, 0x31]);
    let start = Instant::now();
    let frames = read_n(port.as_mut(), 23 * 50, Duration::from_secs(3));
    let elapsed = start.elapsed();
    for f in frames.chunks(23) {
        assert_eq!(f[0], 0x31);
        let words: Vec<u16> = f[1..21]
            .chunks(2)
            .map(|w| u16::from_be_bytes([w[0], w[1]]))
            .collect();
        assert_eq!(checksum(0x31, &words).to_be_bytes(), [f[21], f[22]]);
    }
    // 50 frames at 100 Hz: about half a second.
    assert!(
        elapsed > Duration::from_millis(400) && elapsed < Duration::from_millis(1500),
        "{elapsed:?}"
    );
    port.write_all(&[0x10, 0x00, 0x00]).expect("write");
    std::thread::sleep(Duration::from_millis(100));
    port.clear(serialport::ClearBuffer::Input).expect("flush");
    std::thread::sleep(Duration::from_millis(100));
    let mut rest = [0u8; 64];
    assert!(
        matches!(port.read(&mut rest), Err(e) if e.kind() == std::io::ErrorKind::TimedOut),
        "stream did not stop"
    );
}

#[test]
fn an_unplugged_gx1_disappears_and_comes_back_under_the_same_link() {
    let sim = start("gx1-plug");
    let link = sim.paths().gx1.clone();
    let mut port = open(&link, 38400);
    sim.unplug(Device::Gx1);
    wait_until("the link is gone", || !link.exists());
    let mut buf = [0u8; 8];
    // serialport reports the pty's hang-up (POLLHUP) as BrokenPipe, at once; a
    // port that merely stayed quiet would give TimedOut after its timeout. A long
    // timeout keeps the two far apart on a loaded machine: "at once" is under a
    // fifth of it.
    let quiet_timeout = Duration::from_secs(5);
    port.set_timeout(quiet_timeout).expect("timeout set");
    let asked = Instant::now();
    let err = port
        .read(&mut buf)
        .expect_err("the open port should hang up");
    assert_eq!(err.kind(), std::io::ErrorKind::BrokenPipe, "{err}");
    assert!(
        asked.elapsed() < quiet_timeout / 5,
        "hang-up reported after {:?}",
        asked.elapsed()
    );
    sim.replug(Device::Gx1);
    wait_until("the link is back", || link.exists());
    let mut port = open(&link, 38400);
    port.write_all(&[0xF0]).expect("write");
    assert_eq!(
        read_n(port.as_mut(), 5, Duration::from_secs(2)),
        vec![0xF0, 0x0C, 0x1F, 0x0D, 0x0F]
    );
}

#[test]
fn a_silent_gx1_answers_nothing_until_the_fault_is_cleared() {
    let sim = start("gx1-silent");
    let mut port = open(&sim.paths().gx1, 38400);
    sim.set_fault(
        Device::Gx1,
        Faults {
            silent: true,
            ..Faults::default()
        },
    );
    port.write_all(&[0xF1]).expect("write");
    let mut buf = [0u8; 8];
    assert!(matches!(port.read(&mut buf), Err(e) if e.kind() == std::io::ErrorKind::TimedOut));
    sim.set_fault(Device::Gx1, Faults::default());
    port.write_all(&[0xF1]).expect("write");
    assert_eq!(read_n(port.as_mut(), 5, Duration::from_secs(2)).len(), 5);
}

//! The simulator's sockets and its binary, from outside the process.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hal_sim::{Device, Faults, Simulator, StartOptions, World};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hal-sim-t-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn start(name: &str) -> Simulator {
    Simulator::start(StartOptions {
        dir: temp_dir(name),
        world: World::default(),
        seed: 3,
    })
    .expect("simulator starts")
}

/// Waits until `cond` holds, for at most two seconds (the machine may be loaded).
fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(2);
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting until {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn port_requests(stream: &mut UnixStream, reqs: &[[u8; 4]]) -> Vec<[u8; 2]> {
    let bytes: Vec<u8> = reqs.iter().flatten().copied().collect();
    stream.write_all(&bytes).expect("send");
    let mut out = vec![0u8; 2 * reqs.len()];
    stream.read_exact(&mut out).expect("responses");
    out.chunks(2).map(|c| [c[0], c[1]]).collect()
}

fn w(port: u16, v: u8) -> [u8; 4] {
    let [hi, lo] = port.to_be_bytes();
    [b'W', hi, lo, v]
}

fn r(port: u16) -> [u8; 4] {
    let [hi, lo] = port.to_be_bytes();
    [b'R', hi, lo, 0]
}

fn control(stream: &mut BufReader<UnixStream>, line: &str) -> serde_json::Value {
    writeln!(stream.get_mut(), "{line}").expect("send");
    let mut reply = String::new();
    stream.read_line(&mut reply).expect("reply");
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("`{reply}` is not JSON: {e}"))
}

#[test]
fn port_bus_pipelines_requests_and_reports_undecoded_ports_and_unknown_ops() {
    let sim = start("portbus");
    let mut s = UnixStream::connect(&sim.paths().counter).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(2)))
        .expect("timeout");
    // Counter 1 as an up-counter on SRC1 (devices.md §3), then 300 pulses.
    let setup = [
        w(0x301, 0xFF),
        w(0x301, 0x5F),
        w(0x301, 0x01),
        w(0x300, 0x28),
        w(0x300, 0x01),
        w(0x301, 0x09),
        w(0x300, 0),
        w(0x300, 0),
        w(0x301, 0x61),
    ];
    assert!(
        port_requests(&mut s, &setup)
            .iter()
            .all(|resp| *resp == [0, 0])
    );
    sim.feed_encoder_pulses(1, 300);
    let resp = port_requests(
        &mut s,
        &[
            w(0x301, 0xA1),
            w(0x301, 0x11),
            r(0x300),
            r(0x300),
            r(0x307),
            [b'X', 3, 0, 0],
        ],
    );
    assert_eq!(
        resp,
        vec![[0, 0], [0, 0], [0, 0x2C], [0, 0x01], [2, 0xFF], [1, 0]]
    );
    let stats = sim.counter_stats();
    assert_eq!((stats.not_decoded, stats.unknown_ops), (1, 1));
}

#[test]
fn two_port_bus_clients_share_one_board() {
    let sim = start("portbus2");
    let mut a = UnixStream::connect(&sim.paths().counter).expect("connect");
    let mut b = UnixStream::connect(&sim.paths().counter).expect("connect");
    // Client A makes counter 2 an up-counter on SRC2 and arms it.
    let setup = [
        w(0x301, 0xFF),
        w(0x301, 0x02),
        w(0x300, 0x28),
        w(0x300, 0x02),
        w(0x301, 0x62),
    ];
    port_requests(&mut a, &setup);
    sim.feed_encoder_pulses(2, 517);
    // Client B latches and reads it.
    let resp = port_requests(
        &mut b,
        &[w(0x301, 0xA2), w(0x301, 0x12), r(0x300), r(0x300)],
    );
    assert_eq!(u16::from_le_bytes([resp[2][1], resp[3][1]]), 517);
    assert_eq!(sim.counter_stats().connections, 2);
}

#[test]
fn a_silent_counter_board_reads_as_a_floating_bus() {
    let sim = start("portbus-silent");
    let mut s = UnixStream::connect(&sim.paths().counter).expect("connect");
    sim.set_fault(
        Device::Counter,
        Faults {
            silent: true,
            ..Faults::default()
        },
    );
    assert_eq!(port_requests(&mut s, &[r(0x301)]), vec![[0, 0xFF]]);
}

/// Sends read requests without ever reading the answers, until the simulator stops
/// taking them (its answers fill the socket and it cannot send more).
fn flood_until_the_bus_stalls(stream: &mut UnixStream) {
    stream.set_nonblocking(true).expect("nonblocking");
    let reqs: Vec<u8> = std::iter::repeat_n(r(0x301), 1024).flatten().collect();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut stalled_for = 0;
    while stalled_for < 10 {
        assert!(Instant::now() < deadline, "the bus never stalled");
        match stream.write(&reqs) {
            Ok(_) => stalled_for = 0,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                stalled_for += 1;
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("send: {e}"),
        }
    }
}

#[test]
fn a_port_bus_client_that_never_reads_does_not_stop_the_simulator_from_stopping() {
    let sim = start("portbus-noread");
    let mut s = UnixStream::connect(&sim.paths().counter).expect("connect");
    flood_until_the_bus_stalls(&mut s);
    let (done, stopped) = std::sync::mpsc::channel();
    let started = Instant::now();
    std::thread::spawn(move || {
        sim.stop();
        let _ = done.send(());
    });
    // The serving thread looks at the stop flag at least every 50 ms.
    assert!(
        stopped.recv_timeout(Duration::from_secs(2)).is_ok(),
        "stop did not return within 2 s of a client that never reads"
    );
    assert!(started.elapsed() < Duration::from_secs(2));
    drop(s);
}

#[test]
fn control_socket_answers_truth_stats_faults_camera_and_errors() {
    let sim = start("control");
    let mut c = BufReader::new(UnixStream::connect(&sim.paths().control).expect("connect"));
    let truth = control(&mut c, "truth");
    assert_eq!(truth["wheels"].as_array().map(Vec::len), Some(6));
    assert!(truth["t_s"].as_f64().is_some() && truth["x"].as_f64() == Some(0.0));
    let stats = control(&mut c, "stats");
    assert!(stats["sv203"]["lines_accepted"].is_u64() && stats["gx1"]["frames_sent"].is_u64());
    let f = control(&mut c, "fault gx1 corrupt=0.5 drop=0.1 silent=0");
    assert_eq!(f["ok"], true);
    assert_eq!(f["faults"]["corrupt_rate"], 0.5);
    let dir = sim.paths().control.parent().expect("dir").to_path_buf();
    let ppm = dir.join("left.ppm");
    let cam = control(&mut c, &format!("camera left {}", ppm.display()));
    assert_eq!(cam["width"], 640);
    let bytes = std::fs::read(&ppm).expect("frame written");
    assert!(bytes.starts_with(b"P6\n640 480\n255\n"));
    assert_eq!(bytes.len(), 15 + 640 * 480 * 3);
    assert!(
        control(&mut c, "fly to the moon")["error"]
            .as_str()
            .is_some_and(|e| e.contains("unknown request"))
    );
    assert!(
        control(&mut c, "fault toaster silent=1")["error"]
            .as_str()
            .is_some_and(|e| e.contains("toaster"))
    );
}

#[test]
fn the_control_socket_truth_reports_a_collision_as_a_fact() {
    // A cup half a millimetre ahead of the rover's front (0.18 m axle spacing plus
    // a 44.5 mm wheel radius): the first physics step finds it touching.
    let mut world = World::empty();
    world.objects = World::builtin_objects();
    world.objects.truncate(1);
    world.objects[0].x = 0.2245 + 0.045 + 0.0005;
    world.objects[0].y = 0.0;
    let sim = Simulator::start(StartOptions {
        dir: temp_dir("control-collision"),
        world,
        seed: 3,
    })
    .expect("simulator starts");
    let mut c = BufReader::new(UnixStream::connect(&sim.paths().control).expect("connect"));
    let mut truth = control(&mut c, "truth");
    wait_until("the first physics step", || {
        truth = control(&mut c, "truth");
        truth["t_s"].as_f64().is_some_and(|t| t > 0.0)
    });
    assert_eq!(truth["collisions"], 1, "{truth}");
    assert_eq!(truth["objects"][0]["collisions"], 1, "{truth}");
    assert_eq!(truth["touching"], serde_json::json!([0]), "{truth}");
    assert_eq!(
        truth["blocked"], false,
        "standing still pushes nothing: {truth}"
    );
}

#[test]
fn an_endless_control_line_gets_an_error_and_the_connection_is_closed() {
    let sim = start("control-long");
    let mut s = UnixStream::connect(&sim.paths().control).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(2)))
        .expect("timeout");
    // Far past the 4096-byte limit, and no newline ever.
    s.write_all(&[b'a'; 64 * 1024]).expect("send");
    let mut reader = BufReader::new(s);
    let mut reply = String::new();
    reader
        .read_line(&mut reply)
        .expect("an answer before the read timeout");
    let v: serde_json::Value = serde_json::from_str(&reply).expect("JSON");
    let msg = v["error"].as_str().unwrap_or_default();
    assert!(msg.contains("longer than 4096 bytes"), "{reply}");
    // Then the connection ends (a reset if the rest of the line was never read).
    let mut rest = Vec::new();
    match reader.read_to_end(&mut rest) {
        Ok(_) => {}
        Err(e) => assert_eq!(e.kind(), std::io::ErrorKind::ConnectionReset, "{e}"),
    }
    // The socket still serves other clients.
    let mut other = BufReader::new(UnixStream::connect(&sim.paths().control).expect("connect"));
    assert!(control(&mut other, "truth").get("t_s").is_some());
}

#[test]
fn control_socket_unplugs_and_replugs_the_counter_socket() {
    let sim = start("control-plug");
    let path = sim.paths().counter.clone();
    let mut c = BufReader::new(UnixStream::connect(&sim.paths().control).expect("connect"));
    assert_eq!(control(&mut c, "unplug counter")["plugged"], false);
    wait_until("the socket is gone", || UnixStream::connect(&path).is_err());
    assert_eq!(control(&mut c, "replug counter")["plugged"], true);
    wait_until("the socket is back", || UnixStream::connect(&path).is_ok());
    let mut s = UnixStream::connect(&path).expect("back");
    assert_eq!(port_requests(&mut s, &[r(0x302)]), vec![[0, 0]]);
}

#[test]
fn stopping_the_simulator_removes_every_link_and_socket() {
    let sim = start("stop");
    let paths = sim.paths().clone();
    for p in [&paths.sv203, &paths.gx1, &paths.counter, &paths.control] {
        assert!(
            std::fs::symlink_metadata(p).is_ok(),
            "{} missing",
            p.display()
        );
    }
    sim.stop();
    for p in [&paths.sv203, &paths.gx1, &paths.counter, &paths.control] {
        assert!(
            std::fs::symlink_metadata(p).is_err(),
            "{} left behind",
            p.display()
        );
    }
}

#[test]
fn the_example_world_file_is_the_built_in_world() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/world.toml");
    let world = World::load(std::path::Path::new(path)).expect("example world parses");
    assert_eq!(world, World::default());
}

#[test]
fn a_bad_world_value_names_its_key() {
    let err = World::from_toml_str("[counter]\ncounters = 7\n").expect_err("invalid");
    assert!(err.to_string().contains("counter.counters"), "{err}");
    let err = World::from_toml_str("[rover]\nwheels = 8\n").expect_err("unknown key");
    assert!(err.to_string().contains("wheels"), "{err}");
}

fn binary() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hal-sim"))
}

#[test]
fn the_binary_prints_one_json_line_and_removes_the_links_on_sigterm() {
    let dir = temp_dir("bin");
    let log = dir.join("truth.jsonl");
    let mut child = binary()
        .args([
            "--dir",
            &dir.to_string_lossy(),
            "--seed",
            "9",
            "--truth-log",
            &log.to_string_lossy(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn hal-sim");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("a line");
    let v: serde_json::Value = serde_json::from_str(&line).expect("JSON line");
    for key in ["sv203", "gx1", "counter", "control"] {
        let p = PathBuf::from(v[key].as_str().unwrap_or_else(|| panic!("key {key}")));
        assert!(
            std::fs::symlink_metadata(&p).is_ok(),
            "{key} at {} missing",
            p.display()
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(child.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .expect("signal");
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        assert!(Instant::now() < deadline, "hal-sim did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "{status}");
    let samples = std::fs::read_to_string(&log).expect("truth log");
    assert!(samples.lines().count() >= 3, "{samples}");
    for l in samples.lines() {
        let v: serde_json::Value = serde_json::from_str(l).expect("a JSON line per sample");
        assert!(v["t_s"].is_f64() && v["wheels"].as_array().map(Vec::len) == Some(6));
    }
    assert!(
        std::fs::symlink_metadata(dir.join("sv203")).is_err()
            && std::fs::symlink_metadata(dir.join("counter.sock")).is_err()
    );
}

/// Runs the binary on `world` into `dir`; it must fail with exactly one stderr line,
/// which is returned.
fn one_line_failure(world: &std::path::Path, dir: &std::path::Path) -> String {
    let out = binary()
        .args([
            "--world",
            &world.to_string_lossy(),
            "--dir",
            &dir.to_string_lossy(),
        ])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.lines().count(), 1, "{err}");
    err
}

#[test]
fn the_binary_fails_with_one_clear_line_for_a_bad_world_or_a_missing_dir() {
    let dir = temp_dir("bin-bad");
    let world = dir.join("bad.toml");
    std::fs::write(&world, "[physics]\nstep_hz = 1\n").expect("write");
    let err = one_line_failure(&world, &dir);
    assert!(
        err.contains("physics.step_hz") && err.contains("bad.toml"),
        "{err}"
    );
    std::fs::write(&world, "[rover]\nwheels = 8\n").expect("write");
    let err = one_line_failure(&world, &dir);
    assert!(
        err.contains("`wheels`") && err.contains("line 2, column 1"),
        "{err}"
    );
    let out = binary()
        .args(["--dir", "/nonexistent/hal-sim"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/hal-sim") && err.lines().count() == 1,
        "{err}"
    );
}

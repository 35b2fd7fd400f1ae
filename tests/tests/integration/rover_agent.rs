//! `rover-fw run` as a process against hal-sim on ptys, with a tiny executive in
//! the test: a TCP listener speaking protocol's link core. Real time, real
//! drivers, the real binary (built in this package as `rover-fw-under-test`, or
//! the one `ROVER_FW_BIN` names, e.g. a static release build to measure).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use hal_sim::{Simulator, StartOptions, World};
use protocol::transport::Transport;
use protocol::{Link, Outcome, ToAgent, ToExecutive, name};

/// The example config for hal-sim, with the device paths relative to its directory.
const SIM_CONFIG: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../rover-fw/examples/sim.toml"
));
/// The rover's link timeout in these tests, and its control period.
const LINK_TIMEOUT: Duration = Duration::from_secs(1);
const CONTROL_PERIOD: Duration = Duration::from_millis(100);
/// How long the rover waits for hal-sim's IMU to reply, ms (see `run_rover`).
const SIM_IMU_REPLY_MS: u32 = 500;
/// Servo positions a stopped drive wheel may hold (devices.md: |p - 128| <= 10).
const STOPPED: std::ops::RangeInclusive<u8> = 118..=138;

/// The executive's end of a TCP connection.
struct ExecutiveSocket(TcpStream);

impl Transport for ExecutiveSocket {
    type Error = std::io::Error;

    fn send_frame(&mut self, frame: &[u8]) -> Result<(), std::io::Error> {
        self.0.set_nonblocking(false)?;
        let sent = self.0.write_all(frame);
        self.0.set_nonblocking(true)?;
        sent
    }

    fn recv(&mut self, buf: &mut [u8]) -> Result<usize, std::io::Error> {
        match self.0.read(buf) {
            Ok(0) => Err(std::io::Error::new(
                std::io::ErrorKind::ConnectionAborted,
                "rover closed",
            )),
            Ok(n) => Ok(n),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(0),
            Err(e) => Err(e),
        }
    }
}

/// A tiny executive: accepts the rover, reads what it says, sends commands.
pub struct Executive {
    listener: TcpListener,
    link: Option<Link<ExecutiveSocket, ToAgent, ToExecutive>>,
    /// Everything the rover said on the current connection, in order.
    pub heard: Vec<(Instant, ToExecutive)>,
    last_sent: Instant,
}

impl Executive {
    /// Listens on a free loopback port.
    pub fn listen() -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("listen");
        listener.set_nonblocking(true).expect("non-blocking");
        Self {
            listener,
            link: None,
            heard: Vec::new(),
            last_sent: Instant::now(),
        }
    }

    /// `host:port` to put in the rover's config.
    pub fn address(&self) -> String {
        self.listener.local_addr().expect("address").to_string()
    }

    /// Waits for `rig`'s rover to connect and say Hello; fails at once if the
    /// rover exits first (its log says why).
    pub fn accept(&mut self, within: Duration, rig: &mut Rig) {
        let deadline = Instant::now() + within;
        let stream = loop {
            match self.listener.accept() {
                Ok((stream, _)) => break stream,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if let Some(status) = rig.exited() {
                        panic!("rover-fw exited ({status}) before connecting");
                    }
                    assert!(Instant::now() < deadline, "the rover did not connect");
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => panic!("accept: {e}"),
            }
        };
        stream.set_nonblocking(true).expect("non-blocking");
        self.link = Some(Link::binary(
            ExecutiveSocket(stream),
            name("basestation").expect("name"),
            None,
            None,
        ));
        self.heard.clear();
        self.wait_for(within, "a Hello", |m| matches!(m, ToExecutive::Hello(_)));
    }

    /// Drops the connection, as a killed executive does.
    pub fn hang_up(&mut self) {
        self.link = None;
    }

    /// Sends a command.
    pub fn send(&mut self, message: ToAgent) {
        let link = self.link.as_mut().expect("connected");
        link.send(&message).expect("sent");
        self.last_sent = Instant::now();
    }

    /// When the executive last sent a frame.
    pub fn last_sent(&self) -> Instant {
        self.last_sent
    }

    /// Reads what has arrived; sends a heartbeat every 300 ms when `beat`.
    pub fn pump(&mut self, beat: bool) {
        if beat && self.last_sent.elapsed() > Duration::from_millis(300) && self.link.is_some() {
            self.send(ToAgent::Heartbeat { time_ms: 0 });
        }
        let Some(link) = self.link.as_mut() else {
            return;
        };
        loop {
            match link.poll() {
                Ok(Some(received)) => self.heard.push((Instant::now(), received.message)),
                Ok(None) => break,
                Err(_) => {
                    self.link = None;
                    break;
                }
            }
        }
    }

    /// Pumps, with heartbeats, until a message matches; returns it.
    pub fn wait_for(
        &mut self,
        within: Duration,
        what: &str,
        matches: impl Fn(&ToExecutive) -> bool,
    ) -> ToExecutive {
        let deadline = Instant::now() + within;
        let mut seen = 0;
        loop {
            self.pump(true);
            if let Some((_, m)) = self.heard[seen..].iter().find(|(_, m)| matches(m)) {
                return m.clone();
            }
            seen = self.heard.len();
            assert!(Instant::now() < deadline, "no {what} within {within:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Pumps, with heartbeats, until `done` holds.
    pub fn pump_until(&mut self, within: Duration, what: &str, done: impl Fn() -> bool) {
        let deadline = Instant::now() + within;
        while !done() {
            assert!(Instant::now() < deadline, "not {what} within {within:?}");
            self.pump(true);
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Pumps for `time`, with or without heartbeats.
    pub fn pump_for(&mut self, time: Duration, beat: bool) {
        let end = Instant::now() + time;
        while Instant::now() < end {
            self.pump(beat);
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// A simulator, its directory, the rover process and its config.
pub struct Rig {
    /// The simulator.
    pub sim: Simulator,
    /// Its device directory (the config and the rover's log live there too).
    pub dir: PathBuf,
    rover: Option<Child>,
}

impl Drop for Rig {
    fn drop(&mut self) {
        // A failed assertion anywhere in a test shows what the rover said.
        if std::thread::panicking() {
            eprintln!("rover log ({}):\n{}", self.dir.display(), self.log());
        }
        if let Some(mut rover) = self.rover.take() {
            let _ = rover.kill();
            let _ = rover.wait();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

impl Rig {
    /// Starts hal-sim in a fresh directory.
    pub fn start(test: &str) -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("ra-{}-{n}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("test directory");
        let sim = Simulator::start(StartOptions {
            dir: dir.clone(),
            world: World::default(),
            seed: 7,
        })
        .expect("simulator starts");
        Self {
            sim,
            dir,
            rover: None,
        }
    }

    /// Starts `rover-fw run` on the sim config plus `extra` (TOML) and the keys
    /// `navigation` (TOML) in its `[navigation]` table, the base station at
    /// `address`.
    pub fn run_rover(&mut self, address: &str, navigation: &str, extra: &str) {
        // hal-sim's IMU answers from a thread of this process, beside the
        // cameras it renders and the tests' own loops: on a loaded two-core
        // machine a reply can come later than a real GX1's (the driver's 100 ms),
        // and five late ones in a row are a localisation fault that stops the
        // rover and refuses the next command. What these tests measure (the
        // link failsafe, Updates, arrival) does not depend on that timeout.
        let sim_config = SIM_CONFIG
            .replace("[navigation]\n", &format!("[navigation]\n{navigation}\n"))
            .replace(
                "[imu]\n",
                &format!("[imu]\nreply_timeout_ms = {SIM_IMU_REPLY_MS}\n"),
            );
        assert!(
            sim_config.contains("[imu]\nreply_timeout_ms"),
            "the sim config has no [imu] table to set the reply timeout in"
        );
        let config = format!(
            "{sim_config}\n[link]\ntcp = \"{address}\"\nlink_timeout_s = {}\nretry_s = 0.5\n\
             [camera]\nbackend = \"sim\"\npath = \"control.sock\"\nsettle_ms = 300\n\
             [nav.goal]\ncruise_speed_mps = 0.12\n[nav.heading]\nbias_calibration_s = 0.5\n{extra}\n",
            LINK_TIMEOUT.as_secs_f64()
        );
        let path = self.dir.join("rover.toml");
        std::fs::write(&path, config).expect("config written");
        let log = std::fs::File::create(self.dir.join("rover.log")).expect("log file");
        // ROVER_FW_BIN runs another build of the binary (a release or musl one,
        // to measure it) through the same mission.
        let binary = std::env::var_os("ROVER_FW_BIN")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_rover-fw-under-test")));
        let child = Command::new(binary)
            .args(["run", "--config"])
            .arg(&path)
            .arg("--device-dir")
            .arg(&self.dir)
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("rover-fw starts");
        self.rover = Some(child);
    }

    /// The rover's exit status, once it has exited.
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.rover.as_mut()?.try_wait().ok().flatten()
    }

    /// The rover's log so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("rover.log")).unwrap_or_default()
    }

    /// The rover's process id.
    pub fn rover_pid(&self) -> u32 {
        self.rover.as_ref().expect("running").id()
    }

    /// Sends SIGTERM and waits for the exit status.
    pub fn terminate(&mut self, within: Duration) -> std::process::ExitStatus {
        let mut child = self.rover.take().expect("running");
        let pid = nix::unistd::Pid::from_raw(child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).expect("signal");
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = child.try_wait().expect("wait") {
                return status;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                panic!("rover-fw did not exit within {within:?} of SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Whether every drive wheel holds a stop position.
    pub fn wheels_stopped(&self) -> bool {
        (1..=6).all(|servo| {
            self.sim
                .servo_position(1, servo)
                .is_some_and(|p| STOPPED.contains(&p))
        })
    }

    /// The rover's resident memory, kB.
    pub fn rover_rss_kb(&self) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.rover_pid())).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
    }
}

fn failure(outcome: &Outcome) -> String {
    match outcome {
        Outcome::Failure(reason) => reason.to_string(),
        Outcome::Success => "success".into(),
    }
}

#[test]
fn rover_fw_run_drives_a_goto_takes_a_picture_and_exits_cleanly_on_sigterm() {
    let mut rig = Rig::start("goto");
    let mut exec = Executive::listen();
    // The Goto goes through the navigation loop, at 1 Hz: hal-sim renders its
    // frames in this process, beside the link-loss test's timing.
    rig.run_rover(&exec.address(), "rate_hz = 1.0", "");
    exec.accept(Duration::from_secs(30), &mut rig);
    let hello = exec.heard.iter().find_map(|(_, m)| match m {
        ToExecutive::Hello(h) => Some(h.clone()),
        _ => None,
    });
    let hello = hello.expect("hello");
    assert_eq!(hello.name, "rover1");
    assert!(hello.competences.iter().any(|c| c == "TAKING_PICTURE"));
    exec.wait_for(Duration::from_secs(5), "an Update", |m| {
        matches!(m, ToExecutive::Update(_))
    });
    exec.send(ToAgent::Goto { x: 0.8, y: 0.0 });
    let started = Instant::now();
    let mut rss_kb = 0;
    let arrived = loop {
        exec.pump(true);
        rss_kb = rss_kb.max(rig.rover_rss_kb().unwrap_or(0));
        if let Some(arrived) = exec.heard.iter().find_map(|(_, m)| match m {
            ToExecutive::Arrived { x, y } => Some((*x, *y)),
            _ => None,
        }) {
            break arrived;
        }
        assert!(
            started.elapsed() < Duration::from_secs(40),
            "no arrival\n{}",
            rig.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let truth = rig.sim.truth();
    println!(
        "rover-fw run: arrived at {arrived:?} after {:.1} s, truth ({:.3}, {:.3}), RSS {rss_kb} kB",
        started.elapsed().as_secs_f64(),
        truth.x,
        truth.y
    );
    assert!(
        (f64::from(arrived.0) - 0.8).hypot(f64::from(arrived.1)) <= 0.15,
        "arrived at {arrived:?}"
    );
    assert!((truth.x - 0.8).hypot(truth.y) < 0.25, "truth {truth:?}");
    // The Arrived goes out after the stop is on the wire; hal-sim (in this
    // process) may take a moment to apply it and to let the rover roll out, so
    // that is awaited, then the wheels must stay stopped.
    exec.pump_until(
        Duration::from_secs(3),
        "the wheels stopped after arrival",
        || rig.wheels_stopped() && rig.sim.truth().speed_mps.abs() < 0.01,
    );
    exec.pump_for(Duration::from_millis(500), true);
    assert!(rig.wheels_stopped(), "wheels restarted after arrival");
    assert!(
        rig.sim.truth().speed_mps.abs() < 0.01,
        "{:?}",
        rig.sim.truth()
    );
    // Updates flowed at close to 30 Hz while driving.
    let updates: Vec<Instant> = exec
        .heard
        .iter()
        .filter(|(_, m)| matches!(m, ToExecutive::Update(_)))
        .map(|(at, _)| *at)
        .collect();
    let span = updates.last().copied().expect("updates") - updates[0];
    let rate = (updates.len() - 1) as f64 / span.as_secs_f64();
    assert!((20.0..=31.0).contains(&rate), "{rate:.1} Updates/s");

    // The picture: tilt to the horizon, capture, tilt back, the image, then done.
    exec.send(ToAgent::Execute {
        task_type: name("TAKE_PICTURE").expect("name"),
        task: 4,
    });
    let done = exec.wait_for(Duration::from_secs(30), "the picture's completion", |m| {
        matches!(m, ToExecutive::TaskCompletion { task: 4, .. })
    });
    let ToExecutive::TaskCompletion { outcome, .. } = done else {
        unreachable!()
    };
    assert_eq!(outcome, Outcome::Success, "{}", failure(&outcome));
    let mut reassembler = protocol::image::Reassembler::new(1 << 20, 30_000, 4);
    let image = exec
        .heard
        .iter()
        .filter_map(|(_, m)| match m {
            ToExecutive::Image(chunk) => reassembler.accept(chunk, 0).ok().flatten(),
            _ => None,
        })
        .next()
        .expect("a whole image before the completion");
    assert!(
        image.starts_with(b"P6\n320 240\n255\n"),
        "{:?}",
        &image[..16]
    );
    assert_eq!(image.len(), 15 + 320 * 240 * 3);
    let tilt_moves: Vec<u8> = rig
        .sim
        .servo_events()
        .iter()
        .filter(|e| e.board == 1 && e.servo == 8)
        .map(|e| e.position)
        .collect();
    assert!(
        tilt_moves.contains(&156),
        "tilted to the horizon: {tilt_moves:?}"
    );
    // The tilt back goes through the servo line's scheduler, not the urgent path:
    // it is on the wire soon after, not necessarily before the completion.
    exec.pump_until(Duration::from_secs(2), "tilted back", || {
        rig.sim.servo_position(1, 8) == Some(128)
    });

    // An unknown task type fails at once with a reason.
    exec.send(ToAgent::Execute {
        task_type: name("DRILL_ROCK").expect("name"),
        task: 5,
    });
    let refused = exec.wait_for(Duration::from_secs(2), "a failure", |m| {
        matches!(m, ToExecutive::TaskCompletion { task: 5, .. })
    });
    let ToExecutive::TaskCompletion { outcome, .. } = refused else {
        unreachable!()
    };
    assert!(
        failure(&outcome).contains("unknown task type DRILL_ROCK"),
        "{outcome:?}"
    );

    let status = rig.terminate(Duration::from_secs(10));
    assert!(status.success(), "exit status {status:?}\n{}", rig.log());
    assert!(rig.wheels_stopped());
    println!("rover-fw run: peak RSS while driving {rss_kb} kB");
}

#[test]
fn a_silent_then_killed_executive_stops_the_wheels_in_time_and_the_rover_waits_after_reconnect() {
    let mut rig = Rig::start("link-loss");
    let mut exec = Executive::listen();
    // The failsafe's budget (link timeout plus one control period) is measured
    // here; hal-sim renders the cameras (two 640x480 frames every navigation
    // cycle) in this test's own process, which on a loaded two-core machine
    // delays the stop by up to 0.13 s. Gotos through the navigation loop are the
    // first test's.
    rig.run_rover(&exec.address(), "enabled = false", "");
    exec.accept(Duration::from_secs(30), &mut rig);
    exec.send(ToAgent::Goto { x: 3.0, y: 0.0 });
    let started = Instant::now();
    while rig.sim.truth().speed_mps < 0.05 {
        exec.pump(true);
        assert!(
            started.elapsed() < Duration::from_secs(15),
            "never drove\n{}",
            rig.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    exec.pump_for(Duration::from_millis(500), true);
    // Still driving: a stop from anything else (a fault) would be measured as
    // the link failsafe's.
    assert!(
        rig.sim.truth().speed_mps > 0.05,
        "stopped before the silence: {:?}",
        rig.sim.truth()
    );
    // Silence: the socket stays open, nothing is sent.
    let events_from = rig.sim.servo_events().len();
    let last_frame = exec.last_sent();
    exec.pump_for(LINK_TIMEOUT + Duration::from_millis(800), false);
    let events = rig.sim.servo_events();
    let stopped_at = (1..=6)
        .map(|servo| {
            events[events_from..]
                .iter()
                .find(|e| e.board == 1 && e.servo == servo && STOPPED.contains(&e.position))
                .map(|e| e.at)
                .unwrap_or_else(|| panic!("wheel {servo} never stopped\n{}", rig.log()))
        })
        .max()
        .expect("six wheels");
    let after = stopped_at.saturating_duration_since(last_frame);
    println!(
        "link loss: wheels stopped {:.3} s after the executive's last frame",
        after.as_secs_f64()
    );
    assert!(
        after <= LINK_TIMEOUT + CONTROL_PERIOD,
        "stopped {after:?} after the last frame"
    );
    assert!(rig.wheels_stopped());
    // Killed: the rover dials again and says Hello; it does not move until told.
    exec.hang_up();
    exec.accept(Duration::from_secs(15), &mut rig);
    let held_at = rig.sim.truth();
    exec.pump_for(Duration::from_secs(3), true);
    let now = rig.sim.truth();
    assert!(
        (now.x - held_at.x).hypot(now.y - held_at.y) < 0.01,
        "moved after reconnecting: {held_at:?} -> {now:?}"
    );
    assert!(rig.wheels_stopped());
    // A new command moves it.
    exec.send(ToAgent::Goto { x: 0.0, y: 0.0 });
    let told = Instant::now();
    while rig.sim.truth().speed_mps.abs() < 0.03 {
        exec.pump(true);
        assert!(
            told.elapsed() < Duration::from_secs(10),
            "the new Goto did not drive\n{}",
            rig.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(rig.terminate(Duration::from_secs(10)).success());
}

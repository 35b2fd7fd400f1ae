//! The running simulator: the world and the devices in real time, in background
//! threads, served on ptys and Unix sockets in one directory.

use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::devices::counter::CounterBoard;
use crate::devices::gx1::{Gx1, Gx1Stats};
use crate::devices::sv203::{ServoChange, Sv203Pair, Sv203Stats};
use crate::error::SimError;
use crate::serve::device_dir::DeviceDir;
use crate::serve::portbus::{CounterStats, serve_port_bus};
use crate::serve::pty::{Pty, remove_if_present, replace_symlink};
use crate::serve::serial_server::{LineDevice, SerialServer, TxChunk};
use crate::serve::servo_log::{SERVO_EVENT_CAPACITY, ServoLog};
use crate::world::config::World;
use crate::world::faults::{ByteFate, Device, Faults};
use crate::world::imu::ImuModel;
use crate::world::rover::{RoverWorld, ServoTargets};
use crate::world::truth::GroundTruth;

/// How to start a simulator.
#[derive(Debug, Clone)]
pub struct StartOptions {
    /// Directory for the links and sockets; must exist and be writable.
    pub dir: PathBuf,
    /// The world.
    pub world: World,
    /// Seed of every random process (same seed, same noise).
    pub seed: u64,
}

/// Where the devices are served.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DevicePaths {
    /// Symlink to the SV203 line's pty slave.
    pub sv203: PathBuf,
    /// Symlink to the 3DM-GX1's pty slave.
    pub gx1: PathBuf,
    /// Unix socket of the counter board's port bus (PORTBUS.md).
    pub counter: PathBuf,
    /// Unix socket of the control protocol (CONTROL.md).
    pub control: PathBuf,
}

/// A servo position change that took effect on a board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoEvent {
    /// When it took effect (the CR of its line arrived, plus any `D` delay).
    pub at: Instant,
    /// Board id.
    pub board: u8,
    /// Servo 1-8.
    pub servo: u8,
    /// New position.
    pub position: u8,
}

/// The fault-injection stream of `device`: the world seed's, on the device's own
/// ChaCha stream.
fn fault_rng(seed: u64, device: Device) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xFA17);
    rng.set_stream(device as u64);
    rng
}

/// Everything the threads share under one lock.
pub(crate) struct Core {
    pub world: RoverWorld,
    pub imu: ImuModel,
    pub sv203: Sv203Pair,
    pub gx1: Gx1,
    pub counter: CounterBoard,
    pub counter_stats: CounterStats,
    pub faults: [Faults; 3],
    /// One fault stream per device (indexed by [`Device`]), so what a device's
    /// faults do depends on the seed and its own traffic, not on how its thread
    /// interleaves with the others.
    pub fault_rngs: [ChaCha8Rng; 3],
    pub events: ServoLog,
    pub cfg: World,
    pub seed: u64,
}

impl Core {
    /// Passes a byte of `device` through its faults, counting what happened.
    pub fn inject(&mut self, device: Device, byte: u8) -> (Option<u8>, ByteFate) {
        let fate = self.faults[device as usize].apply(byte, &mut self.fault_rngs[device as usize]);
        let out = match fate {
            ByteFate::Kept(b) | ByteFate::Corrupted(b) => Some(b),
            ByteFate::Dropped => None,
        };
        (out, fate)
    }
}

/// State shared by the simulator's threads.
pub(crate) struct Shared {
    pub core: Mutex<Core>,
    pub stop: AtomicBool,
    pub plugged: [AtomicBool; 3],
    pub epoch: Instant,
    /// The first background thread that panicked, and its panic message.
    pub failure: Mutex<Option<(String, String)>>,
}

impl Shared {
    /// Time since the simulator started.
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// Locks the core; a thread that panicked holding it leaves usable data.
    pub fn lock(&self) -> MutexGuard<'_, Core> {
        self.core.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Records that thread `name` died; the first failure is kept.
    fn record_failure(&self, name: &str, message: String) {
        let mut failure = self.failure.lock().unwrap_or_else(|p| p.into_inner());
        failure.get_or_insert_with(|| (name.to_string(), message));
    }
}

/// Starts a named background thread whose panic is recorded in `shared`, so that a
/// dead device thread shows in [`Simulator::health`] instead of passing for a silent
/// device.
pub(crate) fn spawn_guarded(
    shared: &Arc<Shared>,
    name: &str,
    f: impl FnOnce() + Send + 'static,
) -> std::io::Result<JoinHandle<()>> {
    let (s, thread) = (shared.clone(), format!("hal-sim-{name}"));
    std::thread::Builder::new()
        .name(thread.clone())
        .spawn(move || {
            if let Err(panic) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
                let message = panic
                    .downcast_ref::<&str>()
                    .map(|m| m.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "no message".into());
                s.record_failure(&thread, message);
            }
        })
}

/// The running simulator. Dropping it stops the threads and removes the links.
pub struct Simulator {
    shared: Arc<Shared>,
    paths: DevicePaths,
    threads: Vec<JoinHandle<()>>,
    /// What the simulator created in its directory, removed after the threads stop.
    dir: DeviceDir,
}

struct Sv203Line(Arc<Shared>);
struct Gx1Line(Arc<Shared>);

fn record(
    core: &mut Core,
    out: crate::devices::sv203::Sv203Output,
    chunks: &mut Vec<TxChunk>,
    at: Duration,
) {
    core.events.extend(&out.changes);
    if !out.reply.is_empty() {
        chunks.push(TxChunk {
            bytes: out.reply,
            at,
            baud_after: None,
        });
    }
}

impl LineDevice for Sv203Line {
    fn name(&self) -> &'static str {
        "SV203"
    }
    fn baud(&self) -> u32 {
        crate::devices::sv203::SV203_BAUD
    }
    fn receive(&mut self, byte: u8, at: Duration, out: &mut Vec<TxChunk>) {
        let mut core = self.0.lock();
        core.sv203.feed(byte, at);
        let due = core.sv203.poll(at);
        record(&mut core, due, out, at);
    }
    fn poll(&mut self, now: Duration, out: &mut Vec<TxChunk>) {
        let mut core = self.0.lock();
        if core.sv203.next_deadline().is_some_and(|d| d <= now) {
            let due = core.sv203.poll(now);
            record(&mut core, due, out, now);
        }
    }
    fn next_deadline(&self) -> Option<Duration> {
        self.0.lock().sv203.next_deadline()
    }
    fn faults(&self) -> Faults {
        self.0.lock().faults[Device::Sv203 as usize]
    }
    fn count_baud_mismatch(&mut self, n: u64) {
        self.0.lock().sv203.stats_mut().baud_mismatch_bytes += n;
    }
    fn inject(&mut self, byte: u8) -> Option<u8> {
        let mut core = self.0.lock();
        let (out, fate) = core.inject(Device::Sv203, byte);
        let stats = core.sv203.stats_mut();
        match fate {
            ByteFate::Corrupted(_) => stats.bytes_corrupted += 1,
            ByteFate::Dropped => stats.bytes_dropped += 1,
            ByteFate::Kept(_) => {}
        }
        out
    }
}

fn gx1_chunk(core: &mut Core, reply: crate::devices::gx1::Gx1Reply) -> TxChunk {
    if reply.bias_captured {
        core.imu.capture_bias();
    }
    TxChunk {
        bytes: reply.bytes,
        at: reply.at,
        baud_after: reply.baud_after,
    }
}

impl LineDevice for Gx1Line {
    fn name(&self) -> &'static str {
        "3DM-GX1"
    }
    fn baud(&self) -> u32 {
        self.0.lock().gx1.baud()
    }
    fn receive(&mut self, byte: u8, at: Duration, out: &mut Vec<TxChunk>) {
        let mut guard = self.0.lock();
        let core = &mut *guard;
        let (imu, world) = (&mut core.imu, &core.world);
        if let Some(reply) = core
            .gx1
            .feed(byte, at, &mut || imu.reading(&world.kinematics()))
        {
            out.push(gx1_chunk(core, reply));
        }
    }
    fn poll(&mut self, now: Duration, out: &mut Vec<TxChunk>) {
        let mut guard = self.0.lock();
        let core = &mut *guard;
        let (imu, world) = (&mut core.imu, &core.world);
        if let Some(reply) = core.gx1.poll(now, &mut || imu.reading(&world.kinematics())) {
            out.push(gx1_chunk(core, reply));
        }
    }
    fn next_deadline(&self) -> Option<Duration> {
        self.0.lock().gx1.next_deadline()
    }
    fn faults(&self) -> Faults {
        self.0.lock().faults[Device::Gx1 as usize]
    }
    fn count_baud_mismatch(&mut self, n: u64) {
        self.0.lock().gx1.stats_mut().baud_mismatch_bytes += n;
    }
    fn inject(&mut self, byte: u8) -> Option<u8> {
        let mut core = self.0.lock();
        let (out, fate) = core.inject(Device::Gx1, byte);
        let stats = core.gx1.stats_mut();
        match fate {
            ByteFate::Corrupted(_) => stats.bytes_corrupted += 1,
            ByteFate::Dropped => stats.bytes_dropped += 1,
            ByteFate::Kept(_) => {}
        }
        out
    }
}

/// Steps the world at its fixed rate, in real time, feeding encoder pulses to the
/// counter board.
fn run_physics(shared: Arc<Shared>) {
    let dt = {
        let core = shared.lock();
        1.0 / core.cfg.physics.step_hz
    };
    let tick = Duration::from_secs_f64(dt);
    while !shared.stop.load(Ordering::Relaxed) {
        let now = shared.now().as_secs_f64();
        {
            let mut guard = shared.lock();
            let core = &mut *guard;
            while core.world.time_s() + dt <= now {
                let targets = ServoTargets {
                    positions: core.sv203.positions(),
                };
                let out = core.world.step(dt, &targets);
                for (i, n) in out.pulses.into_iter().enumerate() {
                    core.counter.feed_pulses(i as u8 + 1, n);
                }
            }
        }
        std::thread::sleep(tick);
    }
}

fn spawn(
    shared: &Arc<Shared>,
    name: &'static str,
    f: impl FnOnce() + Send + 'static,
) -> Result<JoinHandle<()>, SimError> {
    spawn_guarded(shared, name, f).map_err(|source| SimError::Thread { what: name, source })
}

/// Binds a socket at `path`, recorded in `dir` as soon as it exists.
fn bind(path: &Path, dir: &mut DeviceDir) -> Result<UnixListener, SimError> {
    remove_stale_socket(path);
    let l = UnixListener::bind(path).map_err(|source| SimError::Link {
        path: path.to_path_buf(),
        source,
    })?;
    dir.created(path);
    l.set_nonblocking(true).map_err(|source| SimError::Link {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(l)
}

/// An I/O error a socket loop waits out (a timeout or an interrupted call) rather
/// than one that ends the connection.
pub(crate) fn is_retry(e: &std::io::Error) -> bool {
    use std::io::ErrorKind;
    matches!(
        e.kind(),
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
    )
}

/// A socket file left by a simulator that was killed is in the way of bind.
pub(crate) fn remove_stale_socket(path: &Path) {
    use std::os::unix::fs::FileTypeExt;
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_socket()) {
        remove_if_present(path);
    }
}

impl Simulator {
    /// Creates the devices, links and sockets in `opts.dir` and starts the threads;
    /// returns once every path can be opened. A start that fails removes whatever
    /// it had created.
    pub fn start(opts: StartOptions) -> Result<Simulator, SimError> {
        opts.world.validate()?;
        let paths = DevicePaths {
            sv203: opts.dir.join("sv203"),
            gx1: opts.dir.join("gx1"),
            counter: opts.dir.join("counter.sock"),
            control: opts.dir.join("control.sock"),
        };
        // From here on every path created is recorded in `dir`, and dropping it on
        // an early return removes them.
        let mut dir = DeviceDir::open(&opts.dir, &[&paths.counter, &paths.control])?;
        let w = &opts.world;
        let core = Core {
            world: RoverWorld::new(w, opts.seed),
            imu: ImuModel::new(w.imu, opts.seed),
            sv203: Sv203Pair::new(w.sv203),
            gx1: Gx1::new(w.gx1),
            counter: CounterBoard::new(w.counter),
            counter_stats: CounterStats::default(),
            faults: [w.faults.sv203, w.faults.gx1, w.faults.counter],
            fault_rngs: Device::ALL.map(|d| fault_rng(opts.seed, d)),
            events: ServoLog::new(SERVO_EVENT_CAPACITY),
            cfg: w.clone(),
            seed: opts.seed,
        };
        let shared = Arc::new(Shared {
            core: Mutex::new(core),
            stop: AtomicBool::new(false),
            plugged: [
                AtomicBool::new(true),
                AtomicBool::new(true),
                AtomicBool::new(true),
            ],
            epoch: Instant::now(),
            failure: Mutex::new(None),
        });
        let link_err = |path: &Path| {
            let path = path.to_path_buf();
            move |source| SimError::Link { path, source }
        };
        let sv_pty = Pty::open_raw("SV203")?;
        replace_symlink(&sv_pty.slave_path, &paths.sv203).map_err(link_err(&paths.sv203))?;
        dir.created(&paths.sv203);
        let gx_pty = Pty::open_raw("3DM-GX1")?;
        replace_symlink(&gx_pty.slave_path, &paths.gx1).map_err(link_err(&paths.gx1))?;
        dir.created(&paths.gx1);
        let counter_listener = bind(&paths.counter, &mut dir)?;
        let control_listener = bind(&paths.control, &mut dir)?;
        // A failed spawn below drops `sim`, which stops the threads already started
        // and then removes the paths.
        let mut sim = Simulator {
            shared: shared.clone(),
            paths: paths.clone(),
            threads: Vec::new(),
            dir,
        };
        let s = shared.clone();
        sim.threads
            .push(spawn(&shared, "physics", move || run_physics(s))?);
        let server = SerialServer::new(
            Sv203Line(shared.clone()),
            paths.sv203.clone(),
            sv_pty,
            shared.clone(),
            Device::Sv203 as usize,
            w.serial.enforce_host_baud,
        );
        sim.threads
            .push(spawn(&shared, "sv203", move || server.run())?);
        let server = SerialServer::new(
            Gx1Line(shared.clone()),
            paths.gx1.clone(),
            gx_pty,
            shared.clone(),
            Device::Gx1 as usize,
            w.serial.enforce_host_baud,
        );
        sim.threads
            .push(spawn(&shared, "gx1", move || server.run())?);
        let (s, p) = (shared.clone(), paths.counter.clone());
        sim.threads.push(spawn(&shared, "portbus", move || {
            serve_port_bus(s, counter_listener, p)
        })?);
        let (s, p) = (shared.clone(), paths.control.clone());
        sim.threads.push(spawn(&shared, "control", move || {
            crate::serve::control::serve_control(s, control_listener, p)
        })?);
        Ok(sim)
    }

    /// Where the devices are.
    pub fn paths(&self) -> &DevicePaths {
        &self.paths
    }

    /// `Err` once a background thread has died (a bug, or a value the world
    /// validation let through): its device no longer answers, and the simulator
    /// should be stopped rather than trusted.
    pub fn health(&self) -> Result<(), SimError> {
        let failure = self
            .shared
            .failure
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        match &*failure {
            None => Ok(()),
            Some((thread, message)) => Err(SimError::ThreadDied {
                thread: thread.clone(),
                message: message.clone(),
            }),
        }
    }

    /// The true state of the world now.
    pub fn truth(&self) -> GroundTruth {
        self.shared.lock().world.truth()
    }

    /// The position servo `servo` (1-8) of board `board` (its id) holds.
    pub fn servo_position(&self, board: u8, servo: u8) -> Option<u8> {
        self.shared.lock().sv203.servo_position(board, servo)
    }

    /// The servo position changes that took effect so far, in order: the last
    /// [`SERVO_EVENT_CAPACITY`](crate::SERVO_EVENT_CAPACITY) of them (see
    /// [`Simulator::servo_events_dropped`]). A caller that polls should use
    /// [`Simulator::servo_events_since`], which copies only what is new.
    pub fn servo_events(&self) -> Vec<ServoEvent> {
        self.servo_events_since(0).0
    }

    /// The servo changes numbered `cursor` or later (numbered from 0 since start)
    /// that are still kept, and the cursor to pass next time. Start with 0.
    pub fn servo_events_since(&self, cursor: u64) -> (Vec<ServoEvent>, u64) {
        let core = self.shared.lock();
        let events = core
            .events
            .since(cursor)
            .map(|c| self.servo_event(c))
            .collect();
        (events, core.events.end())
    }

    /// Servo changes dropped from the front of the log to keep it within
    /// [`SERVO_EVENT_CAPACITY`](crate::SERVO_EVENT_CAPACITY).
    pub fn servo_events_dropped(&self) -> u64 {
        self.shared.lock().events.dropped()
    }

    fn servo_event(&self, c: &ServoChange) -> ServoEvent {
        ServoEvent {
            at: self.shared.epoch + c.at,
            board: c.board,
            servo: c.servo,
            position: c.position,
        }
    }

    /// What the SV203 pair has counted.
    pub fn sv203_stats(&self) -> Sv203Stats {
        self.shared.lock().sv203.stats()
    }

    /// What the 3DM-GX1 has counted.
    pub fn gx1_stats(&self) -> Gx1Stats {
        self.shared.lock().gx1.stats()
    }

    /// What the counter board's port bus has counted.
    pub fn counter_stats(&self) -> CounterStats {
        self.shared.lock().counter_stats
    }

    /// Sets the faults of one device from now on.
    pub fn set_fault(&self, device: Device, faults: Faults) {
        self.shared.lock().faults[device as usize] = faults;
    }

    /// The device disappears: its link (or socket) is removed and open ports hang up.
    pub fn unplug(&self, device: Device) {
        self.shared.plugged[device as usize].store(false, Ordering::Relaxed);
    }

    /// The device comes back under the same path (a new pty behind the link).
    pub fn replug(&self, device: Device) {
        self.shared.plugged[device as usize].store(true, Ordering::Relaxed);
    }

    /// Test hook: `n` extra pulses on the source of counter `counter` (1-10).
    pub fn feed_encoder_pulses(&self, counter: u8, n: u64) {
        self.shared.lock().counter.feed_pulses(counter, n);
    }

    /// Stops the threads and removes the links and sockets.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        // After the joins: a serial thread that replugs its device recreates its link.
        self.dir.remove_created();
    }
}

impl Drop for Simulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start(name: &str) -> Simulator {
        let dir = std::env::temp_dir().join(format!("hal-sim-unit-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        Simulator::start(StartOptions {
            dir,
            world: World::default(),
            seed: 3,
        })
        .expect("simulator starts")
    }

    #[test]
    fn a_panicking_device_thread_is_reported_by_health_with_its_name_and_message() {
        let sim = start("health");
        sim.health().expect("healthy at start");
        spawn_guarded(&sim.shared, "gx1-test", || {
            panic!("bias capture overflowed")
        })
        .expect("spawn")
        .join()
        .expect("the panic is caught");
        let err = sim
            .health()
            .expect_err("the dead thread is reported")
            .to_string();
        assert!(err.contains("hal-sim-gx1-test"), "{err}");
        assert!(err.contains("bias capture overflowed"), "{err}");
        assert!(!err.contains('\n'), "{err}");
    }

    /// Corrupts `n` bytes of each device in an order given by `pattern` and returns
    /// what came out of the 3DM-GX1's line.
    fn gx1_bytes_after(sim: &Simulator, pattern: &[Device], n: usize) -> Vec<Option<u8>> {
        let mut core = sim.shared.lock();
        let mut gx1 = Vec::new();
        for i in 0..n {
            for &d in pattern {
                let (out, _) = core.inject(d, i as u8);
                if d == Device::Gx1 {
                    gx1.push(out);
                }
            }
        }
        gx1
    }

    #[test]
    fn one_device_is_corrupted_the_same_way_whatever_the_other_devices_do() {
        let noisy = Faults {
            corrupt_rate: 0.3,
            drop_rate: 0.1,
            silent: false,
        };
        let mut runs = Vec::new();
        for (name, pattern) in [
            ("fault-a", vec![Device::Gx1]),
            ("fault-b", vec![Device::Sv203, Device::Gx1, Device::Counter]),
            (
                "fault-c",
                vec![Device::Counter, Device::Counter, Device::Gx1],
            ),
        ] {
            let sim = start(name);
            for d in Device::ALL {
                sim.set_fault(d, noisy);
            }
            runs.push(gx1_bytes_after(&sim, &pattern, 2000));
        }
        assert!(runs[0].iter().any(|b| b.is_none()), "some bytes dropped");
        assert!(
            runs[1] == runs[0] && runs[2] == runs[0],
            "the gx1 stream differs"
        );
    }

    #[test]
    fn servo_events_keep_the_newest_up_to_the_capacity_and_count_the_rest() {
        let sim = start("servo-cap");
        let change = |i: usize| ServoChange {
            at: Duration::from_micros(i as u64),
            board: 1,
            servo: 1,
            position: (i % 256) as u8,
        };
        let changes: Vec<ServoChange> = (0..SERVO_EVENT_CAPACITY + 5).map(change).collect();
        sim.shared.lock().events.extend(&changes);
        let events = sim.servo_events();
        assert_eq!(events.len(), SERVO_EVENT_CAPACITY);
        assert_eq!(sim.servo_events_dropped(), 5);
        assert_eq!(events[0].at, sim.shared.epoch + Duration::from_micros(5));
        let (tail, next) = sim.servo_events_since(SERVO_EVENT_CAPACITY as u64 + 3);
        assert_eq!((tail.len(), next), (2, SERVO_EVENT_CAPACITY as u64 + 5));
    }
}

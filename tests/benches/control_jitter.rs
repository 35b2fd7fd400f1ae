//! The control loop's period with the SV203 line on its own writer thread, against
//! hal-sim's boards at 9600 baud: the real loop runner at 20 Hz, all ten moving
//! servos (six drive, four steering) given a new target every cycle.
//!
//! Two runs: "inline", the servo lines written from inside the control cycle (as
//! before the writer thread: each cycle spends the wire time the scheduler planned),
//! and "writer thread", the control cycle only setting targets. Prints, per run, the
//! period jitter |period - 50 ms| (p50, p99, max), the time one cycle spent in the
//! actuator, and what reached the boards. Run:
//! `cargo bench -p tests --bench control_jitter`.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hal_sim::{Simulator, StartOptions, World};
use rover_fw::app::devices::open_servos;
use rover_fw::config::Config;
use rover_fw::drivers::serial::{SerialError, SerialPort, StdDelay};
use rover_fw::drivers::sv203::{OutputScheduler, SpeedLevel, SteeringAngle, Sv203};
use rover_fw::runtime::clock::{Clock, SystemClock};
use rover_fw::runtime::hardware::{DriveActuator, DriveCommand, HardwareError};
use rover_fw::runtime::runner::NavLoops;
use rover_fw::runtime::shared::{Failsafe, Shared};
use rover_fw::runtime::tasks::NavLoop;

const SIM_CONFIG: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../rover-fw/examples/sim.toml"
));
const RUN: Duration = Duration::from_secs(15);
const CONTROL_HZ: f64 = 20.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("control-jitter-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world: World::default(),
        seed: 3,
    })?;
    let mut config = Config::parse(SIM_CONFIG)?;
    config.relocate_devices(&dir);
    println!(
        "control loop at {CONTROL_HZ} Hz for {} s, ten servos retargeted every cycle, SV203 at {} baud",
        RUN.as_secs(),
        config.sv203.baud
    );
    println!(
        "{:<14} {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>8}",
        "servo output",
        "cycles",
        "jit p50",
        "jit p99",
        "jit max",
        "work p99",
        "work max",
        "moves",
        "dropped"
    );
    let inline = InlineServos::open(&config)?;
    report("inline", &sim, inline)?;
    let writer = open_servos(&config)?;
    report("writer thread", &sim, writer)?;
    sim.stop();
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Runs the loop over `servos` and prints its line of figures.
fn report<A: DriveActuator + 'static>(
    name: &str,
    sim: &Simulator,
    servos: A,
) -> Result<(), Box<dyn std::error::Error>> {
    let moves_before = sim.servo_events().len();
    let dropped_before = sim.sv203_stats();
    let run = run_loop(servos);
    std::thread::sleep(Duration::from_millis(300));
    let moves = sim.servo_events().len() - moves_before;
    let dropped = sim.sv203_stats();
    let mut jitter: Vec<f64> = run
        .starts
        .windows(2)
        .map(|w| (ms(w[1] - w[0]) - 1e3 / CONTROL_HZ).abs())
        .collect();
    jitter.sort_by(f64::total_cmp);
    let mut work = run.work_ms.clone();
    work.sort_by(f64::total_cmp);
    println!(
        "{:<14} {:>7} {:>8.2}ms {:>8.2}ms {:>8.2}ms {:>8.2}ms {:>8.2}ms {:>8} {:>8}",
        name,
        run.starts.len(),
        percentile(&jitter, 0.50),
        percentile(&jitter, 0.99),
        percentile(&jitter, 1.0),
        percentile(&work, 0.99),
        percentile(&work, 1.0),
        moves,
        (dropped.dropped_too_fast + dropped.dropped_too_long)
            - (dropped_before.dropped_too_fast + dropped_before.dropped_too_long),
    );
    if run.errors > 0 {
        println!("  {} cycles failed on the line", run.errors);
    }
    Ok(())
}

struct Run {
    starts: Vec<Instant>,
    work_ms: Vec<f64>,
    errors: u64,
}

/// The real loop runner with one loop: a control cycle that sends a new command.
fn run_loop<A: DriveActuator + 'static>(servos: A) -> Run {
    let actuator = Arc::new(Mutex::new(servos));
    let shared = Shared::new(Failsafe::new(Arc::clone(&actuator)));
    let record = Arc::new(Mutex::new(Run {
        starts: Vec::new(),
        work_ms: Vec::new(),
        errors: 0,
    }));
    let mut loops = NavLoops::new();
    loops.add(
        Box::new(Retarget {
            actuator,
            record: Arc::clone(&record),
            cycle: 0,
        }),
        CONTROL_HZ,
        u32::MAX,
    );
    let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
    let end = clock.now() + RUN;
    let stop_clock = Arc::clone(&clock);
    loops.run_threaded(clock, shared, Duration::from_millis(20), move |_| {
        stop_clock.now() >= end
    });
    let mut run = record.lock().unwrap_or_else(|p| p.into_inner());
    std::mem::replace(
        &mut *run,
        Run {
            starts: Vec::new(),
            work_ms: Vec::new(),
            errors: 0,
        },
    )
}

/// A control cycle whose command moves all ten servos every time.
struct Retarget<A> {
    actuator: Arc<Mutex<A>>,
    record: Arc<Mutex<Run>>,
    cycle: u64,
}

impl<A: DriveActuator> NavLoop for Retarget<A> {
    fn name(&self) -> &'static str {
        "control"
    }

    fn cycle(&mut self, _dt_s: f64, _shared: &Shared) -> Result<(), HardwareError> {
        let start = Instant::now();
        let c = self.cycle;
        self.cycle += 1;
        // Levels 1..6 and back, angles over +-0.3 rad: a new position for every
        // servo in every cycle.
        let level = SpeedLevel::new(1 + (c % 6) as i8).unwrap_or(SpeedLevel::STOP);
        let angle = 0.3 * (((c % 12) as f64) / 6.0 - 1.0) + 0.01;
        let command = DriveCommand {
            wheel_levels: [level; 6],
            steering_rad: [angle, -angle, angle * 0.5, -angle * 0.5],
        };
        let result = self
            .actuator
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .apply(&command);
        let mut record = self.record.lock().unwrap_or_else(|p| p.into_inner());
        record.starts.push(start);
        record.work_ms.push(ms(start.elapsed()));
        if result.is_err() {
            record.errors += 1;
        }
        Ok(())
    }
}

/// The servo line written from inside the control cycle: what the actuator did
/// before the writer thread.
struct InlineServos {
    boards: Sv203<SerialPort, StdDelay>,
    scheduler: OutputScheduler,
    config: Config,
    last_step: Option<Instant>,
}

impl InlineServos {
    fn open(config: &Config) -> Result<Self, Box<dyn std::error::Error>> {
        let line = &config.sv203;
        let port = SerialPort::open(&line.path, line.baud)?;
        let boards = Sv203::new(port, StdDelay, line.driver_config());
        let scheduler =
            OutputScheduler::new::<SerialError>(line.scheduler_config(), &line.all_servos())
                .map_err(|e| format!("{e}"))?;
        Ok(Self {
            boards,
            scheduler,
            config: config.clone(),
            last_step: None,
        })
    }
}

impl DriveActuator for InlineServos {
    fn apply(&mut self, command: &DriveCommand) -> Result<(), HardwareError> {
        let line = &self.config.sv203;
        let drive = line.drive_calibration();
        for (address, &level) in line.drive_servos().into_iter().zip(&command.wheel_levels) {
            self.scheduler
                .set_target::<SerialError>(address, drive.position(level))?;
        }
        for (i, (address, &angle)) in line
            .steering_servos()
            .into_iter()
            .zip(&command.steering_rad)
            .enumerate()
        {
            let calibration = line.steering_calibration(i);
            self.scheduler.set_steering::<SerialError>(
                address,
                SteeringAngle(angle),
                &calibration,
            )?;
        }
        let now = Instant::now();
        let dt_us = self
            .last_step
            .replace(now)
            .map_or(50_000.0, |last| (now - last).as_secs_f64() * 1e6);
        for planned in &self.scheduler.step(dt_us).lines {
            self.boards.send_line(planned)?;
        }
        Ok(())
    }

    fn stop_all(&mut self) -> Result<(), HardwareError> {
        let stop = self
            .config
            .sv203
            .drive_calibration()
            .position(SpeedLevel::STOP);
        let moves: Vec<_> = self
            .config
            .sv203
            .drive_servos()
            .into_iter()
            .map(|a| (a, stop))
            .collect();
        self.boards.move_servos(&moves)?;
        Ok(())
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index.min(sorted.len() - 1)]
}

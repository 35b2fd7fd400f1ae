//! `hal-sim`: simulated rover world with device emulators on pseudo-terminals.
//!
//! `hal-sim [--world FILE] --dir DIR [--seed N] [--truth-log FILE]` serves the
//! devices in DIR, prints one JSON line naming them, and runs until SIGINT or SIGTERM.

use std::io::Write;
use std::os::fd::AsFd;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use hal_sim::{Simulator, StartOptions, World};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::signal::{SigSet, Signal};
use nix::sys::signalfd::{SfdFlags, SignalFd};

/// How often the main thread checks that every simulator thread is alive, ms.
const HEALTH_CHECK_MS: u16 = 100;

/// Serves emulated rover devices (SV203 pair, 3DM-GX1, counter board) on
/// pseudo-terminals and Unix sockets, inside a simulated world.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// World file (TOML); the built-in world without it.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Directory for the device links and sockets.
    #[arg(long)]
    dir: PathBuf,
    /// Seed of every random process.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the ground truth to this file, one JSON line per sample.
    #[arg(long)]
    truth_log: Option<PathBuf>,
    /// Ground-truth samples per second in the log.
    #[arg(long, default_value_t = 20.0)]
    truth_hz: f64,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("hal-sim: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let world = match &cli.world {
        Some(path) => World::load(path)?,
        None => World::default(),
    };
    // Block the stop signals before any thread starts so every thread inherits the
    // mask and the main thread alone receives them in `wait`.
    let mut stop = SigSet::empty();
    stop.add(Signal::SIGINT);
    stop.add(Signal::SIGTERM);
    stop.thread_block().context("cannot block SIGINT/SIGTERM")?;
    if !(cli.truth_hz > 0.0 && cli.truth_hz <= 1000.0) {
        anyhow::bail!(
            "--truth-hz {} is out of range: use 0-1000 samples per second",
            cli.truth_hz
        );
    }
    let log = match &cli.truth_log {
        Some(path) => Some(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create truth log {}", path.display()))?,
        ),
        None => None,
    };
    let sim = Arc::new(Simulator::start(StartOptions {
        dir: cli.dir,
        world,
        seed: cli.seed,
    })?);
    let done = Arc::new(AtomicBool::new(false));
    let logger = log.map(|file| {
        let (sim, done) = (sim.clone(), done.clone());
        let period = Duration::from_secs_f64(1.0 / cli.truth_hz);
        std::thread::spawn(move || log_truth(&sim, &done, file, period))
    });
    let p = sim.paths();
    let line = serde_json::json!({
        "sv203": p.sv203,
        "gx1": p.gx1,
        "counter": p.counter,
        "control": p.control,
        "seed": cli.seed,
    });
    println!("{line}");
    let outcome = wait_for_stop(&stop, &sim);
    done.store(true, Ordering::Relaxed);
    if let Some(Err(e)) = logger.map(|h| h.join().unwrap_or(Ok(()))) {
        eprintln!("hal-sim: truth log stopped: {e}");
    }
    match Arc::try_unwrap(sim) {
        Ok(sim) => sim.stop(),
        Err(sim) => drop(sim),
    }
    outcome
}

/// Waits for SIGINT or SIGTERM (`Ok`) or for a simulator thread to die (`Err`): a
/// dead device thread ends the process instead of passing for a silent device.
fn wait_for_stop(stop: &SigSet, sim: &Simulator) -> anyhow::Result<()> {
    let signals = SignalFd::with_flags(stop, SfdFlags::SFD_NONBLOCK)
        .context("cannot wait for SIGINT/SIGTERM")?;
    loop {
        sim.health()?;
        let mut fds = [PollFd::new(signals.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(HEALTH_CHECK_MS)) {
            Ok(_) | Err(nix::errno::Errno::EINTR) => {}
            Err(e) => return Err(e).context("cannot wait for SIGINT/SIGTERM"),
        }
        if let Some(info) = signals
            .read_signal()
            .context("cannot read SIGINT/SIGTERM")?
        {
            let name = Signal::try_from(info.ssi_signo as i32)
                .map_or_else(|_| info.ssi_signo.to_string(), |s| format!("{s:?}"));
            eprintln!("hal-sim: {name} received, removing the devices");
            return Ok(());
        }
    }
}

/// Writes one ground-truth JSON line every `period` until `done`.
fn log_truth(
    sim: &Simulator,
    done: &AtomicBool,
    file: std::fs::File,
    period: Duration,
) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(file);
    let mut next = Instant::now();
    while !done.load(Ordering::Relaxed) {
        serde_json::to_writer(&mut out, &sim.truth())?;
        out.write_all(b"\n")?;
        out.flush()?;
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    Ok(())
}

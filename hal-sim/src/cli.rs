//! The `hal-sim` command line, as a library function so that another binary (the
//! base station's demo) can serve the devices as a child process of its own.
//!
//! `hal-sim [--world FILE] --dir DIR [--seed N] [--truth-log FILE]` serves the
//! devices in DIR, prints one JSON line naming them, and runs until SIGINT or SIGTERM.
//! `hal-sim dataset --out DIR --frames N [--seed S] [--cell-px C] [--world FILE]`
//! writes labelled camera frames of random scenes and prints one JSON line
//! summing them up.

use std::io::Write;
use std::os::fd::AsFd;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::{DEFAULT_CELL_PX, DatasetOptions, Simulator, StartOptions, World};
use anyhow::Context;
use clap::{Parser, Subcommand};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::signal::{SigSet, Signal};
use nix::sys::signalfd::{SfdFlags, SignalFd};

/// How often the main thread checks that every simulator thread is alive, ms.
const HEALTH_CHECK_MS: u16 = 100;

/// Serves emulated rover devices (SV203 pair, 3DM-GX1, counter board) on
/// pseudo-terminals and Unix sockets, inside a simulated world.
#[derive(Parser)]
#[command(
    name = "hal-sim",
    version,
    about,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// World file (TOML); the built-in world without it.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Directory for the device links and sockets.
    #[arg(long, required = true)]
    dir: Option<PathBuf>,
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

#[derive(Subcommand)]
enum Command {
    /// Writes labelled camera frames of random scenes (hal-sim README, "Dataset").
    Dataset {
        /// Directory for the frames; created if missing, must hold no frames yet.
        #[arg(long)]
        out: PathBuf,
        /// Number of frames, 1 to 100000.
        #[arg(long)]
        frames: u64,
        /// Seed of every random choice: the same seed writes the same files.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Side of a label cell, pixels; must divide the image's width and height.
        #[arg(long, default_value_t = DEFAULT_CELL_PX)]
        cell_px: u32,
        /// World file whose rover and camera (size, focal length, mounting) are
        /// used; the built-in world's without it.
        #[arg(long)]
        world: Option<PathBuf>,
    },
}

/// Parses `args` (the first is the program name) as the `hal-sim` command line and
/// runs it; `Err` says what failed. Help and usage errors print and exit, as clap's
/// do.
pub fn run_from<I, T>(args: I) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = Cli::parse_from(args);
    match cli.command {
        Some(Command::Dataset {
            out,
            frames,
            seed,
            cell_px,
            world,
        }) => dataset(out, frames, seed, cell_px, world),
        None => serve(cli),
    }
}

fn load_world(path: Option<&PathBuf>) -> anyhow::Result<World> {
    Ok(match path {
        Some(path) => World::load(path)?,
        None => World::default(),
    })
}

fn dataset(
    out: PathBuf,
    frames: u64,
    seed: u64,
    cell_px: u32,
    world: Option<PathBuf>,
) -> anyhow::Result<()> {
    let world = load_world(world.as_ref())?;
    let summary = crate::write_dataset(&DatasetOptions {
        out,
        frames,
        seed,
        cell_px,
        world,
    })?;
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

fn serve(cli: Cli) -> anyhow::Result<()> {
    let world = load_world(cli.world.as_ref())?;
    let Some(dir) = cli.dir else {
        anyhow::bail!("--dir is required: the directory for the device links and sockets");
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
        dir,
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

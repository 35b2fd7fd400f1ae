//! `hal-sim`: simulated rover world with device emulators on pseudo-terminals.
//!
//! `hal-sim [--world FILE] --dir DIR [--seed N]` serves the devices in DIR, prints
//! one JSON line naming them, and runs until SIGINT or SIGTERM.

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use hal_sim::{Simulator, StartOptions, World};
use nix::sys::signal::{SigSet, Signal};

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
    let sim = Simulator::start(StartOptions {
        dir: cli.dir,
        world,
        seed: cli.seed,
    })?;
    let p = sim.paths();
    let line = serde_json::json!({
        "sv203": p.sv203,
        "gx1": p.gx1,
        "counter": p.counter,
        "control": p.control,
        "seed": cli.seed,
    });
    println!("{line}");
    let signal = stop.wait().context("cannot wait for SIGINT/SIGTERM")?;
    eprintln!("hal-sim: {signal:?} received, removing the devices");
    sim.stop();
    Ok(())
}

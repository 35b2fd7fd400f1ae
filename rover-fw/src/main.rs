//! `rover-fw`: the rover's onboard firmware.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use rover_fw::config::Config;
use rover_fw::drivers::check;

/// Onboard firmware for the rover's PC/104 computer.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Open every configured device and report what answers; exit status 0 only
    /// when every device answered.
    Check {
        /// The rover's config file (see rover-fw/rover.toml).
        #[arg(long)]
        config: PathBuf,
        /// Take relative device paths of the config relative to this directory
        /// (for hal-sim: the directory given to `hal-sim --dir`).
        #[arg(long)]
        device_dir: Option<PathBuf>,
    },
}

fn main() -> anyhow::Result<ExitCode> {
    match Cli::parse().command {
        Command::Check { config, device_dir } => run_check(&config, device_dir.as_deref()),
    }
}

fn run_check(
    config: &std::path::Path,
    device_dir: Option<&std::path::Path>,
) -> anyhow::Result<ExitCode> {
    let config = Config::load(config, device_dir).context("cannot start the device check")?;
    let reports = check::check_all(&config);
    for report in &reports {
        print!("{report}");
    }
    let answered = reports.iter().filter(|r| r.answered).count();
    println!("{answered} of {} devices answered", reports.len());
    Ok(if answered == reports.len() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

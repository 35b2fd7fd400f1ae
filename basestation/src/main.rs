//! `basestation`: mission planning and coordination on the laptop.

use clap::{Parser, Subcommand};

/// Plans, dispatches and monitors a mixed team of rovers and astronauts.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a scenario (not implemented yet).
    Plan,
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Plan => anyhow::bail!("`basestation plan` is not implemented yet"),
    }
}

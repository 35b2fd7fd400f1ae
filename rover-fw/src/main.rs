//! `rover-fw`: the rover's onboard firmware.

use clap::{Parser, Subcommand};

/// Onboard firmware for the rover's PC/104 computer.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Open every configured device and report what answers (not implemented yet).
    Check,
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Check => anyhow::bail!("`rover-fw check` is not implemented yet"),
    }
}

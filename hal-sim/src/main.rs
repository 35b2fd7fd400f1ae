//! `hal-sim`: simulated rover world with device emulators on pseudo-terminals.

use clap::Parser;

/// Serves emulated rover devices on pseudo-terminals.
#[derive(Parser)]
#[command(version, about)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _ = Cli::parse();
    anyhow::bail!("hal-sim is not implemented yet")
}

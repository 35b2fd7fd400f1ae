//! `basestation log ...`: reading mission logs back.

use std::path::{Path, PathBuf};

use clap::Subcommand;

/// The `log` subcommands.
#[derive(Subcommand)]
pub(super) enum LogCommand {
    /// Print what happened in a mission log.
    Summary {
        /// The MCAP file.
        file: PathBuf,
    },
}

/// Runs one `log` subcommand.
pub(super) fn log_command(cmd: LogCommand) -> anyhow::Result<()> {
    match cmd {
        LogCommand::Summary { file } => log_summary(&file),
    }
}

/// `log summary FILE`: the log's summary, as text for a terminal.
fn log_summary(file: &Path) -> anyhow::Result<()> {
    let summary = basestation::mission_log::summarize_file(file)?;
    print!("{}", summary.render());
    Ok(())
}

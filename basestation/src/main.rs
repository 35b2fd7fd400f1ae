//! `basestation`: mission planning and coordination on the laptop.
//!
//! A thin entry point: the commands live in [`cli`], the work in the library.

mod cli;

fn main() -> anyhow::Result<std::process::ExitCode> {
    cli::run()
}

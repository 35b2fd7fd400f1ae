//! The `basestation` command line: argument parsing and one file per command group.
//!
//! - [`plan`]: `plan` and `check-plan`, with the readable schedule.
//! - [`scenario`]: `scenario list|show|random`.
//! - [`mission`]: `run`, `sim-agent` and `demo`, the commands that start a runtime.
//! - [`log`]: `log summary`.
//! - [`web_ui`]: the `--ui` side of `run` and `demo`.
//!
//! This is the binary's edge: errors are `anyhow` here, typed in the library.

mod log;
mod mission;
mod plan;
mod scenario;
mod web_ui;

use std::path::PathBuf;
use std::process::ExitCode;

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
    /// Plan a scenario file or a built-in scenario.
    Plan(plan::PlanArgs),
    /// Validate a plan against a scenario and print its score or every broken rule.
    CheckPlan {
        /// Scenario file (.toml or .json) or built-in name.
        #[arg(long)]
        scenario: String,
        /// Plan file in the `plan --json` format.
        #[arg(long)]
        plan: PathBuf,
    },
    /// Built-in scenarios and the scenario generator.
    #[command(subcommand)]
    Scenario(scenario::ScenarioCommand),
    /// Run a mission: listen for agents, plan when the team is complete, execute.
    Run {
        /// Mission file (see basestation/examples/mission.toml).
        #[arg(long)]
        mission: PathBuf,
        #[command(flatten)]
        ui: basestation::ui::UiArgs,
    },
    /// Run one simulated agent of a mission as its own process.
    SimAgent {
        /// Mission file.
        #[arg(long)]
        mission: PathBuf,
        /// Agent id.
        #[arg(long)]
        agent: String,
        /// Executive address to connect to (default: the mission's `listen`).
        #[arg(long)]
        connect: Option<std::net::SocketAddr>,
    },
    /// Mission logs.
    #[command(subcommand)]
    Log(log::LogCommand),
    /// Run a whole mission on this machine: simulated agents beside one rover on
    /// the real stack (hal-sim's devices and `rover-fw run`), or all simulated.
    Demo(mission::DemoArgs),
    /// `hal-sim` itself, for the demo's child process (takes hal-sim's arguments).
    #[command(hide = true)]
    DeviceSim {
        /// hal-sim's arguments.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// `rover-fw` itself, for the demo's child process (takes rover-fw's arguments).
    #[command(hide = true)]
    Rover {
        /// rover-fw's arguments.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
}

/// Parses the command line and runs the command it names; the exit status says
/// whether it succeeded.
pub fn run() -> anyhow::Result<ExitCode> {
    let done = |outcome: anyhow::Result<()>| outcome.map(|()| ExitCode::SUCCESS);
    match Cli::parse().command {
        Command::Plan(args) => done(plan::plan(&args)),
        Command::CheckPlan { scenario, plan } => done(plan::check_plan(&scenario, &plan)),
        Command::Scenario(cmd) => done(scenario::scenario_command(cmd)),
        Command::Run { mission, ui } => done(mission::run_mission(&mission, &ui)),
        Command::SimAgent {
            mission,
            agent,
            connect,
        } => done(mission::sim_agent(&mission, &agent, connect)),
        Command::Log(cmd) => done(log::log_command(cmd)),
        Command::Demo(args) => done(mission::demo(&args)),
        Command::DeviceSim { args } => done(hal_sim::cli::run_from(
            std::iter::once("hal-sim".into()).chain(args),
        )),
        Command::Rover { args } => {
            rover_fw::app::cli::run_from(std::iter::once("rover-fw".into()).chain(args))
        }
    }
}

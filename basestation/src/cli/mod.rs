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
    /// Run a whole mission with simulated agents on this machine.
    Demo(mission::DemoArgs),
}

/// Parses the command line and runs the command it names.
pub fn run() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Plan(args) => plan::plan(&args),
        Command::CheckPlan { scenario, plan } => plan::check_plan(&scenario, &plan),
        Command::Scenario(cmd) => scenario::scenario_command(cmd),
        Command::Run { mission, ui } => mission::run_mission(&mission, &ui),
        Command::SimAgent {
            mission,
            agent,
            connect,
        } => mission::sim_agent(&mission, &agent, connect),
        Command::Log(cmd) => log::log_command(cmd),
        Command::Demo(args) => mission::demo(&args),
    }
}

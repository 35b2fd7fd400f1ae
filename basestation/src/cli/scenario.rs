//! `basestation scenario ...`: the built-in scenarios and the scenario generator.

use anyhow::{Context, bail};
use basestation::Scenario;
use basestation::planner::builtin::{self, GeneratorConfig};
use basestation::planner::random_team::{self, TeamConfig};
use clap::Subcommand;

/// The `scenario` subcommands.
#[derive(Subcommand)]
pub(super) enum ScenarioCommand {
    /// List the built-in scenarios.
    List,
    /// Print a built-in scenario as a TOML scenario file.
    Show {
        /// Built-in name.
        name: String,
        /// Print JSON instead of TOML.
        #[arg(long)]
        json: bool,
    },
    /// Print a random scenario of the thesis's kind (or, with any of --agents, --solo,
    /// --energy or --precedence, a team of that size and kind).
    Random {
        /// Number of tasks.
        #[arg(long, default_value_t = 24)]
        tasks: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Number of agents (1 to 128), the thesis's four profiles repeated.
        #[arg(long)]
        agents: Option<usize>,
        /// Only task types one agent can do alone (no coalitions).
        #[arg(long)]
        solo: bool,
        /// Energy of every agent (default 200, the thesis's kind).
        #[arg(long)]
        energy: Option<f64>,
        /// Chance that a task must wait for a random earlier one (default 0.15).
        #[arg(long)]
        precedence: Option<f64>,
        /// Print JSON instead of TOML.
        #[arg(long)]
        json: bool,
    },
}

/// Runs one `scenario` subcommand.
pub(super) fn scenario_command(cmd: ScenarioCommand) -> anyhow::Result<()> {
    match cmd {
        ScenarioCommand::List => {
            for name in builtin::NAMES {
                println!("{name:<18} {}", builtin::describe(name).unwrap_or(""));
            }
            Ok(())
        }
        ScenarioCommand::Show { name, json } => match builtin::scenario(&name) {
            Some(s) => print_scenario(&s, json),
            None => bail!(
                "no built-in scenario \"{name}\" - try: {}",
                builtin::NAMES.join(", ")
            ),
        },
        ScenarioCommand::Random {
            tasks,
            seed,
            agents,
            solo,
            energy,
            precedence,
            json,
        } => {
            let name = format!("random-{tasks}-{seed}");
            if agents.is_none() && !solo && energy.is_none() && precedence.is_none() {
                let cfg = GeneratorConfig::thesis_kind(&name, tasks, seed);
                return print_scenario(&builtin::generate(&cfg), json);
            }
            let cfg = TeamConfig {
                name,
                seed,
                agents: agents.unwrap_or(4),
                tasks,
                solo,
                energy: energy.unwrap_or(200.0),
                precedence: precedence.unwrap_or(0.15),
            };
            let s = random_team::generate(&cfg).context("cannot generate that scenario")?;
            print_scenario(&s, json)
        }
    }
}

/// Prints `s` as a scenario file, TOML or JSON.
fn print_scenario(s: &Scenario, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(s)?);
    } else {
        print!("{}", s.to_toml_string());
    }
    Ok(())
}

//! `basestation scenario ...`: the built-in scenarios and the scenario generator.

use anyhow::bail;
use basestation::Scenario;
use basestation::planner::builtin::{self, GeneratorConfig};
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
    /// Print a random scenario of the thesis's kind.
    Random {
        /// Number of tasks.
        #[arg(long, default_value_t = 24)]
        tasks: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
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
        ScenarioCommand::Random { tasks, seed, json } => {
            let cfg = GeneratorConfig::thesis_kind(&format!("random-{tasks}-{seed}"), tasks, seed);
            print_scenario(&builtin::generate(&cfg), json)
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

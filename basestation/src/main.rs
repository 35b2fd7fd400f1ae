//! `basestation`: mission planning and coordination on the laptop.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use basestation::builtin::{self, GeneratorConfig};
use basestation::model::Model;
use basestation::plan::{Action, Plan};
use basestation::{Branching, Budget, CancelToken, Planner, Scenario, validate};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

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
    Plan(PlanArgs),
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
    Scenario(ScenarioCommand),
}

#[derive(clap::Args)]
struct PlanArgs {
    /// Scenario file (.toml or .json) or built-in name (see `scenario list`).
    #[arg(long)]
    scenario: String,
    /// Planning time limit in milliseconds.
    #[arg(long, default_value_t = 1000)]
    time_limit_ms: u64,
    /// Fixed branching factor (the B closest tasks per agent); without it the search
    /// widens from 1 as time allows.
    #[arg(long)]
    branching: Option<usize>,
    /// Seed of the randomised search.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Search threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Stop after this many expansions (reproducible runs with --threads 1).
    #[arg(long)]
    max_expansions: Option<u64>,
    /// Print the plan as the spec's JSON.
    #[arg(long)]
    json: bool,
    /// Draw the map and the schedule to this SVG file.
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Subcommand)]
enum ScenarioCommand {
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

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Plan(args) => plan(&args),
        Command::CheckPlan { scenario, plan } => check_plan(&scenario, &plan),
        Command::Scenario(cmd) => scenario_command(cmd),
    }
}

/// A built-in name, or a file path.
fn load_scenario(arg: &str) -> anyhow::Result<Scenario> {
    if let Some(s) = builtin::scenario(arg) {
        return Ok(s);
    }
    let path = Path::new(arg);
    if !path.exists() {
        bail!(
            "no scenario file {arg} and no built-in scenario of that name - built-ins are: {}",
            builtin::NAMES.join(", ")
        );
    }
    Ok(Scenario::load(path)?)
}

fn plan(args: &PlanArgs) -> anyhow::Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let budget = Budget {
        time_limit: Duration::from_millis(args.time_limit_ms),
        branching: match args.branching {
            Some(b) => Branching::Fixed(b),
            None => Branching::Widening { max: usize::MAX },
        },
        seed: args.seed,
        threads: args.threads,
        max_expansions: args.max_expansions,
    };
    let progress = (args.time_limit_ms > 1000).then(|| progress_bar(args.time_limit_ms));
    let cancel = CancelToken::new();
    let outcome = Planner::plan(&scenario, &budget, &cancel, |best| {
        if let Some(bar) = &progress {
            bar.set_position((best.elapsed_ms as u64).min(args.time_limit_ms));
            bar.set_message(format!("best: {} tasks, makespan {:.1} s", best.tasks_done, best.makespan_s));
        }
    })?;
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    for w in &outcome.warnings {
        eprintln!("warning: {w}");
    }
    let plan = outcome.plan;
    if let Some(path) = &args.plot {
        let model = Model::new(&scenario)?;
        basestation::plot::draw(&model, &plan, path)
            .with_context(|| format!("cannot draw the plan to {}", path.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&plan)?);
    } else {
        print!("{}", readable(&plan));
    }
    Ok(())
}

fn progress_bar(limit_ms: u64) -> ProgressBar {
    let bar = ProgressBar::new(limit_ms);
    bar.set_style(
        ProgressStyle::with_template("planning [{bar:30}] {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // Draws on stderr (the default target), so stdout stays clean for --json.
    bar.enable_steady_tick(Duration::from_millis(100));
    bar
}

/// A schedule per agent, for people.
fn readable(plan: &Plan) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {} tasks (value {}), makespan {:.2} s{}",
        plan.scenario,
        plan.tasks_done,
        plan.value,
        plan.makespan_s,
        plan.rescue_arrival_s.map_or(String::new(), |r| format!(", rescue arrives at {r:.2} s"))
    );
    let _ = writeln!(
        out,
        "searched {:.1} ms, {} expansions, {} partial plans{}",
        plan.elapsed_ms,
        plan.expansions,
        plan.partial_plans,
        if plan.exhausted { ", exhausted" } else { "" }
    );
    let mut agents: Vec<&str> = Vec::new();
    for a in &plan.actions {
        for id in a.agents() {
            if !agents.contains(&id.as_str()) {
                agents.push(id);
            }
        }
    }
    agents.sort_unstable();
    for id in agents {
        let _ = writeln!(out, "\n{id}:");
        for a in plan.actions.iter().filter(|a| a.agents().iter().any(|x| x == id)) {
            let what = match a {
                Action::Goto { to, .. } => format!("goto ({:.2}, {:.2})", to[0], to[1]),
                Action::Execute { task, .. } => format!("execute {task}"),
                Action::Cooperate { task, agents, .. } => format!("cooperate on {task} with {}", agents.join(", ")),
                Action::Rescue { target, .. } => format!("rescue {target}"),
            };
            let _ = writeln!(out, "  {:>9.2} - {:>9.2} s  {what}", a.start_s(), a.end_s());
        }
    }
    if !plan.unassigned.is_empty() {
        let _ = writeln!(out, "\nnot done:");
        for u in &plan.unassigned {
            let _ = writeln!(out, "  {}: {}", u.task, u.reason);
        }
    }
    out
}

fn check_plan(scenario: &str, plan_path: &Path) -> anyhow::Result<()> {
    let scenario = load_scenario(scenario)?;
    let text = std::fs::read_to_string(plan_path)
        .with_context(|| format!("cannot read plan file {}", plan_path.display()))?;
    let plan: Plan = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a plan in the `plan --json` format", plan_path.display()))?;
    let model = Model::new(&scenario)?;
    match validate::check_plan(&model, &plan) {
        Ok(score) => {
            println!(
                "valid: {} tasks, value {}, makespan {:.3} s{}",
                plan.tasks_done,
                score.value,
                score.makespan_s,
                score.rescue_arrival_s.map_or(String::new(), |r| format!(", rescue arrival {r:.3} s"))
            );
            Ok(())
        }
        Err(errors) => {
            for e in &errors {
                println!("{e}");
            }
            bail!("{}: {} broken rule(s)", plan_path.display(), errors.len())
        }
    }
}

fn scenario_command(cmd: ScenarioCommand) -> anyhow::Result<()> {
    let print = |s: &Scenario, json: bool| -> anyhow::Result<()> {
        if json {
            println!("{}", serde_json::to_string_pretty(s)?);
        } else {
            print!("{}", s.to_toml_string());
        }
        Ok(())
    };
    match cmd {
        ScenarioCommand::List => {
            for name in builtin::NAMES {
                println!("{name:<18} {}", builtin::describe(name).unwrap_or(""));
            }
            Ok(())
        }
        ScenarioCommand::Show { name, json } => match builtin::scenario(&name) {
            Some(s) => print(&s, json),
            None => bail!("no built-in scenario \"{name}\" - try: {}", builtin::NAMES.join(", ")),
        },
        ScenarioCommand::Random { tasks, seed, json } => {
            let cfg = GeneratorConfig::thesis_kind(&format!("random-{tasks}-{seed}"), tasks, seed);
            print(&builtin::generate(&cfg), json)
        }
    }
}

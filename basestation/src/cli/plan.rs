//! `basestation plan` and `basestation check-plan`: the planner from the command line.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use basestation::planner::model::Model;
use basestation::planner::validate;
use basestation::{Action, Branching, Budget, CancelToken, Improvement, Plan, Planner, Scenario};
use indicatif::{ProgressBar, ProgressStyle};

/// The arguments of `plan`.
#[derive(clap::Args)]
pub(super) struct PlanArgs {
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

/// A built-in name, or a file path.
fn load_scenario(arg: &str) -> anyhow::Result<Scenario> {
    Ok(basestation::demo::load_scenario(arg)?)
}

/// `plan`: plans the scenario and prints the plan, readable or as JSON.
pub(super) fn plan(args: &PlanArgs) -> anyhow::Result<()> {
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
    let (outcome, improvements) =
        Planner::plan_with_history(&scenario, &budget, &cancel, |best| {
            if let Some(bar) = &progress {
                bar.set_position((best.elapsed_ms as u64).min(args.time_limit_ms));
                bar.set_message(format!(
                    "best: {} tasks, makespan {:.1} s",
                    best.tasks_done, best.makespan_s
                ));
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
        basestation::planner::plot_quality::draw_with_quality(&model, &plan, &improvements, path)
            .with_context(|| format!("cannot draw the plan to {}", path.display()))?;
    }
    if args.json {
        let out = PlanJson {
            plan: &plan,
            improvements: &improvements,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print!("{}", readable(&plan));
    }
    Ok(())
}

/// The progress bar of a long planning call, on stderr.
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
        plan.rescue_arrival_s
            .map_or(String::new(), |r| format!(", rescue arrives at {r:.2} s"))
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
        for a in plan
            .actions
            .iter()
            .filter(|a| a.agents().iter().any(|x| x == id))
        {
            let _ = writeln!(
                out,
                "  {:>9.2} - {:>9.2} s  {}",
                a.start_s(),
                a.end_s(),
                action_text(a)
            );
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

/// One action as a line of an agent's schedule.
fn action_text(a: &Action) -> String {
    match a {
        Action::Goto { to, .. } => format!("goto ({:.2}, {:.2})", to[0], to[1]),
        Action::Execute { task, .. } => format!("execute {task}"),
        Action::Cooperate { task, agents, .. } => {
            format!("cooperate on {task} with {}", agents.join(", "))
        }
        Action::Rescue { target, .. } => format!("rescue {target}"),
    }
}

/// `check-plan`: prints the plan's score, or every rule it breaks and fails.
pub(super) fn check_plan(scenario: &str, plan_path: &Path) -> anyhow::Result<()> {
    let scenario = load_scenario(scenario)?;
    let text = std::fs::read_to_string(plan_path)
        .with_context(|| format!("cannot read plan file {}", plan_path.display()))?;
    let plan = parse_plan(&text).with_context(|| {
        format!(
            "{}: not a plan in the `plan --json` format",
            plan_path.display()
        )
    })?;
    let model = Model::new(&scenario)?;
    match validate::check_plan(&model, &plan) {
        Ok(score) => {
            println!(
                "valid: {} tasks, value {}, makespan {:.3} s{}",
                plan.tasks_done,
                score.value,
                score.makespan_s,
                score
                    .rescue_arrival_s
                    .map_or(String::new(), |r| format!(", rescue arrival {r:.3} s"))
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

/// The `plan --json` output: the spec's plan and, after it, every improvement of the
/// best plan during the call.
#[derive(serde::Serialize)]
struct PlanJson<'a> {
    #[serde(flatten)]
    plan: &'a Plan,
    improvements: &'a [Improvement],
}

/// A plan in the `plan --json` format; its `improvements` log, when present, must be
/// well formed but is not part of what is checked.
fn parse_plan(text: &str) -> anyhow::Result<Plan> {
    let mut value: serde_json::Value = serde_json::from_str(text)?;
    if let Some(log) = value.as_object_mut().and_then(|o| o.remove("improvements")) {
        serde_json::from_value::<Vec<Improvement>>(log).context("bad `improvements` list")?;
    }
    Ok(serde_json::from_value(value)?)
}

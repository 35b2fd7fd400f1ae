//! `basestation`: mission planning and coordination on the laptop.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use basestation::builtin::{self, GeneratorConfig};
use basestation::model::Model;
use basestation::plan::{Action, Plan};
use basestation::random_team::{self, TeamConfig};
use basestation::{Branching, Budget, CancelToken, Improvement, Planner, Scenario, validate};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use tokio::sync::broadcast::error::RecvError;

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
    /// Run a mission: listen for agents, plan when the team is complete, execute.
    Run {
        /// Mission file (see basestation/examples/mission.toml).
        #[arg(long)]
        mission: PathBuf,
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
    Log(LogCommand),
    /// Run a whole mission with simulated agents on this machine.
    Demo(DemoArgs),
}

#[derive(Subcommand)]
enum LogCommand {
    /// Print what happened in a mission log.
    Summary {
        /// The MCAP file.
        file: PathBuf,
    },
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

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Plan(args) => plan(&args),
        Command::CheckPlan { scenario, plan } => check_plan(&scenario, &plan),
        Command::Scenario(cmd) => scenario_command(cmd),
        Command::Run { mission } => run_mission(&mission),
        Command::SimAgent {
            mission,
            agent,
            connect,
        } => sim_agent(&mission, &agent, connect),
        Command::Log(LogCommand::Summary { file }) => log_summary(&file),
        Command::Demo(args) => demo(&args),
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
        basestation::plot_quality::draw_with_quality(&model, &plan, &improvements, path)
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

/// The `plan --json` output: the spec's plan and, after it, every improvement of the
/// best plan during the call.
#[derive(serde::Serialize)]
struct PlanJson<'a> {
    #[serde(flatten)]
    plan: &'a Plan,
    improvements: &'a [Improvement],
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
            let what = match a {
                Action::Goto { to, .. } => format!("goto ({:.2}, {:.2})", to[0], to[1]),
                Action::Execute { task, .. } => format!("execute {task}"),
                Action::Cooperate { task, agents, .. } => {
                    format!("cooperate on {task} with {}", agents.join(", "))
                }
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

/// A plan in the `plan --json` format; its `improvements` log, when present, must be
/// well formed but is not part of what is checked.
fn parse_plan(text: &str) -> anyhow::Result<Plan> {
    let mut value: serde_json::Value = serde_json::from_str(text)?;
    if let Some(log) = value.as_object_mut().and_then(|o| o.remove("improvements")) {
        serde_json::from_value::<Vec<Improvement>>(log).context("bad `improvements` list")?;
    }
    Ok(serde_json::from_value(value)?)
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
                return print(&builtin::generate(&cfg), json);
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
            print(&s, json)
        }
    }
}

#[derive(clap::Args)]
struct DemoArgs {
    /// Built-in scenario name or scenario file.
    #[arg(long, default_value = "thesis-base")]
    scenario: String,
    /// Seed of the simulated agents and the planner.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mission clock speed-up of every simulated agent.
    #[arg(long, default_value_t = 10.0)]
    speedup: f64,
    /// Mission time of the astronaut's emergency, s (negative: none).
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    emergency_at: f64,
    /// Write the mission log (MCAP) here.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Print only the summary, its last line one JSON object.
    #[arg(long)]
    json: bool,
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn run_mission(path: &Path) -> anyhow::Result<()> {
    use basestation::mission::Mission;
    init_tracing();
    let mission = Mission::load(path)?;
    runtime()?.block_on(async {
        let listener = tokio::net::TcpListener::bind(mission.listen)
            .await
            .with_context(|| format!("cannot listen for agents on {}", mission.listen))?;
        let (log, writer) = match &mission.log {
            Some(p) => {
                let (l, w) = basestation::mission_log::MissionLog::create(p)?;
                (l, Some(w))
            }
            None => (basestation::mission_log::MissionLog::disabled(), None),
        };
        tracing::info!("listening for agents on {}", mission.listen);
        let shutdown = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        let summary =
            basestation::executive::run_mission(&mission, listener, log, shutdown, |obs| {
                let mut rx = obs.events.subscribe();
                tokio::spawn(async move {
                    loop {
                        match rx.recv().await {
                            Ok(e) => println!("{}", basestation::demo::render(&e)),
                            // A slow terminal misses some lines, never the rest of them.
                            Err(RecvError::Lagged(n)) => {
                                tracing::warn!("{n} events not shown (the terminal fell behind)")
                            }
                            Err(RecvError::Closed) => break,
                        }
                    }
                });
            })
            .await?;
        for line in basestation::demo::summary_lines(&summary) {
            println!("{line}");
        }
        if let Some(w) = writer {
            w.finish()?;
        }
        Ok(())
    })
}

fn sim_agent(
    path: &Path,
    agent: &str,
    connect: Option<std::net::SocketAddr>,
) -> anyhow::Result<()> {
    init_tracing();
    let mission = basestation::mission::Mission::load(path)?;
    let addr = connect.unwrap_or(mission.listen);
    runtime()?.block_on(async {
        let stop = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        let exit = basestation::sim_agent::run(&mission, agent, addr, stop).await?;
        tracing::info!("{agent}: {exit:?}");
        Ok(())
    })
}

fn log_summary(file: &Path) -> anyhow::Result<()> {
    let summary = basestation::mission_log::summarize_file(file)?;
    print!("{}", summary.render());
    Ok(())
}

fn demo(args: &DemoArgs) -> anyhow::Result<()> {
    let opts = basestation::demo::DemoOptions {
        scenario: args.scenario.clone(),
        seed: args.seed,
        speedup: args.speedup,
        emergency_at_s: (args.emergency_at >= 0.0).then_some(args.emergency_at),
        log: args.log.clone(),
        verbose: !args.json,
        wall_limit: Duration::from_secs(300),
    };
    if !(opts.speedup.is_finite() && opts.speedup >= 0.1 && opts.speedup <= 1000.0) {
        bail!("--speedup must be between 0.1 and 1000");
    }
    let json = args.json;
    let summary = runtime()?.block_on(basestation::demo::run_demo(&opts, |line| {
        if !json {
            println!("{line}");
        }
    }))?;
    for line in basestation::demo::summary_lines(&summary) {
        println!("{line}");
    }
    if json {
        println!("{}", basestation::demo::summary_json(&summary));
    }
    Ok(())
}

//! Anytime benchmarks of the planner with its improvement phase: plan quality at short
//! budgets against the best any setting finds in 10 s, and a 128-agent team.
//!
//! Run with `cargo run --release -p basestation --example anytime_bench [quick]`;
//! `quick` uses 1 s instead of 10 s as the long budget. Figures go to
//! `basestation/BENCHMARKS.md`. Every figure is printed with the load average, since
//! the development machine is shared.

use std::time::{Duration, Instant};

use basestation::planner::builtin;
use basestation::planner::model::Model;
use basestation::planner::random_team::{TeamConfig, generate};
use basestation::planner::validate::check_plan;
use basestation::{Branching, Budget, CancelToken, Improvement, Plan, Planner, Scenario};

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn run(
    s: &Scenario,
    ms: u64,
    branching: Branching,
    seed: u64,
    threads: usize,
) -> (Plan, Vec<Improvement>) {
    let budget = Budget {
        time_limit: Duration::from_millis(ms),
        branching,
        seed,
        threads,
        max_expansions: None,
    };
    let (outcome, history) = Planner::plan_with_history(s, &budget, &CancelToken::new(), |_| {})
        .unwrap_or_else(|e| panic!("{} must plan: {e}", s.name));
    let model = Model::new(s).expect("a valid scenario compiles");
    if let Err(e) = check_plan(&model, &outcome.plan) {
        panic!(
            "{}: an invalid plan: {}",
            s.name,
            e.iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    (outcome.plan, history)
}

fn label(b: Branching) -> String {
    match b {
        Branching::Fixed(b) => format!("B={b}"),
        Branching::Widening { .. } => "widening".to_string(),
    }
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

/// A setting, a time limit and the (tasks, makespan) of each seed's plan.
type Row = (Branching, u64, Vec<(usize, f64)>);

/// Plans per seed at each budget; then the best makespan any setting reached at the
/// long budget for each task count, and how far each budget's plans are from it.
fn quality(name: &str, short: &[u64], long: u64, seeds: &[u64]) {
    let Some(s) = builtin::scenario(name) else {
        return;
    };
    println!(
        "\n## {name}: seeds {seeds:?}, 2 threads (load at start {})\n",
        load()
    );
    let settings = [
        Branching::Widening { max: usize::MAX },
        Branching::Fixed(2),
        Branching::Fixed(4),
        Branching::Fixed(6),
    ];
    let mut rows: Vec<Row> = Vec::new();
    for &ms in short.iter().chain([long].iter()) {
        for &b in &settings {
            if ms != long && b != settings[0] {
                continue;
            }
            let per_seed = seeds
                .iter()
                .map(|&seed| {
                    let (p, _) = run(&s, ms, b, seed, 2);
                    (p.tasks_done, p.makespan_s)
                })
                .collect();
            rows.push((b, ms, per_seed));
        }
    }
    let most = rows
        .iter()
        .flat_map(|r| r.2.iter().map(|p| p.0))
        .max()
        .unwrap_or(0);
    let best_at = |tasks: usize| {
        rows.iter()
            .filter(|r| r.1 == long)
            .flat_map(|r| r.2.iter())
            .filter(|p| p.0 == tasks)
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min)
    };
    println!(
        "| setting | limit | tasks per seed | makespan per seed (s) | mean makespan at {most} tasks | vs best {long} ms plan at {most} tasks |"
    );
    println!("|---|---|---|---|---|---|");
    for (b, ms, per_seed) in &rows {
        let tasks: Vec<String> = per_seed.iter().map(|p| p.0.to_string()).collect();
        let spans: Vec<String> = per_seed.iter().map(|p| format!("{:.1}", p.1)).collect();
        let at_most: Vec<f64> = per_seed
            .iter()
            .filter(|p| p.0 == most)
            .map(|p| p.1)
            .collect();
        let (m, vs) = if at_most.len() == per_seed.len() {
            let m = mean(&at_most);
            (
                format!("{m:.1}"),
                format!("{:+.1} %", (m / best_at(most) - 1.0) * 100.0),
            )
        } else {
            (
                "-".into(),
                format!(
                    "{} of {} seeds at {most} tasks",
                    at_most.len(),
                    per_seed.len()
                ),
            )
        };
        println!(
            "| {} | {ms} ms | {} | {} | {m} | {vs} |",
            label(*b),
            tasks.join(" "),
            spans.join(" ")
        );
    }
    println!(
        "\nbest {long} ms plan at {most} tasks: {:.1} s; load at end {}",
        best_at(most),
        load()
    );
}

fn large_team() {
    let s = generate(&TeamConfig {
        name: "team-128-500".into(),
        seed: 1,
        agents: 128,
        tasks: 500,
        solo: false,
        energy: 2000.0,
        precedence: 0.05,
    })
    .expect("a valid configuration");
    println!(
        "\n## 128 agents, 500 tasks (scenario random --agents 128 --tasks 500 --energy 2000 --precedence 0.05)\n"
    );
    println!(
        "| threads | limit | wall (ms) | tasks done | makespan (s) | first plan (ms) | first full plan (ms) | load |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for threads in [1, 2] {
        for ms in [1u64, 10, 100, 1000] {
            let started = Instant::now();
            let (p, history) = run(&s, ms, Branching::Widening { max: usize::MAX }, 1, threads);
            let wall = started.elapsed().as_secs_f64() * 1e3;
            let first = history
                .iter()
                .find(|i| i.tasks_done > 0)
                .map(|i| format!("{:.1}", i.elapsed_ms));
            let full = history
                .iter()
                .find(|i| i.tasks_done == 500)
                .map(|i| format!("{:.1}", i.elapsed_ms));
            println!(
                "| {threads} | {ms} ms | {wall:.1} | {} | {:.1} | {} | {} | {} |",
                p.tasks_done,
                p.makespan_s,
                first.unwrap_or_else(|| "-".into()),
                full.unwrap_or_else(|| "-".into()),
                load()
            );
        }
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let long = if quick { 1000 } else { 10_000 };
    println!(
        "# anytime planner benchmarks ({} cores available, load {})",
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        load()
    );
    large_team();
    quality("thesis-24", &[10, 100, 1000], long, &[1, 2, 3, 4, 5]);
    quality("thesis-100", &[10, 100, 1000], long, &[1, 2, 3, 4, 5]);
}

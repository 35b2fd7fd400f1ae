//! Planner benchmarks: plan quality against planning time (thesis Figure 4.10) on the
//! 24- and 100-task cases, emergency re-plan latency, and search throughput.
//!
//! Run with `cargo run --release -p basestation --example planner_bench [quick]`;
//! `quick` skips the 10 s column; `emergency` runs only the emergency re-plan. Figures go to `basestation/BENCHMARKS.md`.

use std::time::{Duration, Instant};

use basestation::planner::builtin;
use basestation::planner::expected_state::expected_state;
use basestation::planner::scenario::{HelpRequest, Scenario};
use basestation::{Branching, Budget, CancelToken, Plan, Planner};

fn run(s: &Scenario, ms: u64, branching: Branching, seed: u64, threads: usize) -> Plan {
    let budget = Budget {
        time_limit: Duration::from_millis(ms),
        branching,
        seed,
        threads,
        max_expansions: None,
    };
    match Planner::plan(s, &budget, &CancelToken::new(), |_| {}) {
        Ok(outcome) => outcome.plan,
        Err(e) => panic!("built-in scenario {} must plan: {e}", s.name),
    }
}

fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

fn label(b: Branching) -> String {
    match b {
        Branching::Fixed(b) => format!("B={b}"),
        Branching::Widening { .. } => "widening".to_string(),
    }
}

fn quality_table(name: &str, limits: &[u64], seeds: &[u64]) {
    let Some(s) = builtin::scenario(name) else {
        return;
    };
    println!("\n## {name}: tasks done / makespan (s), mean ± sd over seeds {seeds:?}, 2 threads\n");
    let header: Vec<String> = limits.iter().map(|ms| format!("{ms} ms")).collect();
    println!("| branching | {} |", header.join(" | "));
    println!("|---|{}", "---|".repeat(limits.len()));
    let configs = [
        Branching::Fixed(2),
        Branching::Fixed(4),
        Branching::Fixed(6),
        Branching::Widening { max: usize::MAX },
    ];
    for b in configs {
        let mut cells = Vec::new();
        for &ms in limits {
            let plans: Vec<Plan> = seeds.iter().map(|&seed| run(&s, ms, b, seed, 2)).collect();
            let (tm, tsd) = mean_sd(
                &plans
                    .iter()
                    .map(|p| p.tasks_done as f64)
                    .collect::<Vec<_>>(),
            );
            let (mm, msd) = mean_sd(&plans.iter().map(|p| p.makespan_s).collect::<Vec<_>>());
            let exhausted = if plans.iter().all(|p| p.exhausted) {
                " (exh.)"
            } else {
                ""
            };
            cells.push(format!(
                "{tm:.1} ± {tsd:.1} / {mm:.1} ± {msd:.1}{exhausted}"
            ));
        }
        println!("| {} | {} |", label(b), cells.join(" | "));
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn emergency_latency(runs: usize) {
    let Some(s) = builtin::scenario("thesis-24") else {
        return;
    };
    let first = run(&s, 1000, Branching::Fixed(4), 1, 2);
    let mut mid = expected_state(&s, &first, first.makespan_s / 2.0);
    mid.state.help.push(HelpRequest {
        astronaut: "astronaut0".into(),
        kind: HelpRequest::EMERGENCY.into(),
    });
    println!(
        "\n## emergency re-plan, thesis-24 at t = {:.1} s of a {:.1} s plan ({} of 24 tasks done by then)\n",
        first.makespan_s / 2.0,
        first.makespan_s,
        mid.state.done.len()
    );
    println!(
        "| time limit | branching | latency p50 (ms) | p99 (ms) | max (ms) | tasks planned (mean) |"
    );
    println!("|---|---|---|---|---|---|");
    // The optimal rescue: the earliest direct arrival of a life-supporting agent.
    let astronaut = mid
        .agents
        .iter()
        .find(|a| a.id == "astronaut0")
        .map(|a| a.position)
        .unwrap_or_default();
    let earliest = (mid.agents.iter())
        .filter(|a| a.id != "astronaut0" && a.life_support && !mid.state.disabled.contains(&a.id))
        .map(|a| {
            (
                (a.position[0] - astronaut[0]).hypot(a.position[1] - astronaut[1]),
                a,
            )
        })
        .filter(|(d, a)| d * a.energy_per_meter <= a.energy)
        .map(|(d, a)| d / a.speed)
        .fold(f64::INFINITY, f64::min);
    for (ms, b) in [
        (1u64, Branching::Fixed(1)),
        (3, Branching::Fixed(2)),
        (3, Branching::Widening { max: usize::MAX }),
    ] {
        let mut lat = Vec::with_capacity(runs);
        let mut tasks = 0.0;
        for seed in 0..runs as u64 {
            let t0 = Instant::now();
            let plan = run(&mid, ms, b, seed, 2);
            lat.push(t0.elapsed().as_secs_f64() * 1e3);
            let arrival = plan.rescue_arrival_s.expect("the rescue must be planned");
            assert!(
                (arrival - earliest).abs() < 1e-5,
                "the rescue arrives at {arrival} s, not the earliest {earliest} s"
            );
            tasks += plan.tasks_done as f64;
        }
        lat.sort_by(f64::total_cmp);
        println!(
            "| {ms} ms | {} | {:.2} | {:.2} | {:.2} | {:.1} |",
            label(b),
            percentile(&lat, 0.5),
            percentile(&lat, 0.99),
            lat[lat.len() - 1],
            tasks / runs as f64
        );
    }
}

fn throughput() {
    println!("\n## search throughput, one thread, 2 s each\n");
    println!("| scenario | branching | expansions | expansions/s per core |");
    println!("|---|---|---|---|");
    for name in ["thesis-24", "thesis-100"] {
        let Some(s) = builtin::scenario(name) else {
            continue;
        };
        for b in [Branching::Fixed(4), Branching::Widening { max: usize::MAX }] {
            let plan = run(&s, 2000, b, 1, 1);
            let rate = plan.expansions as f64 / (plan.elapsed_ms / 1e3);
            println!(
                "| {name} | {} | {} | {:.0} |",
                label(b),
                plan.expansions,
                rate
            );
        }
    }
}

fn main() {
    if std::env::args().any(|a| a == "emergency") {
        emergency_latency(200);
        return;
    }
    let quick = std::env::args().any(|a| a == "quick");
    let limits: &[u64] = if quick {
        &[10, 100, 1000]
    } else {
        &[10, 100, 1000, 10_000]
    };
    println!(
        "# planner benchmarks ({} cores available)",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    throughput();
    emergency_latency(200);
    quality_table("thesis-24", limits, &[1, 2, 3]);
    quality_table("thesis-100", limits, &[1, 2]);
}

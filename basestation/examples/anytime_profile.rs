//! Where a short planning budget goes: the improvements log of each seed's call, then
//! how many seeds ended at each number of tasks.
//!
//! `cargo run --release -p basestation --example anytime_profile -- SCENARIO MS [SEEDS] [THREADS]`

use std::collections::BTreeMap;
use std::time::Duration;

use basestation::planner::builtin;
use basestation::{Branching, Budget, CancelToken, Planner};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("thesis-100", String::as_str);
    let ms: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(100);
    let seeds: u64 = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(5);
    let threads: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(2);
    let Some(s) = builtin::scenario(name) else {
        eprintln!("no built-in scenario {name}");
        return;
    };
    let mut ends: BTreeMap<usize, usize> = BTreeMap::new();
    let mut makespans = Vec::new();
    for seed in 1..=seeds {
        let budget = Budget {
            time_limit: Duration::from_millis(ms),
            branching: Branching::Widening { max: usize::MAX },
            seed,
            threads,
            max_expansions: None,
        };
        let Ok((out, history)) =
            Planner::plan_with_history(&s, &budget, &CancelToken::new(), |_| {})
        else {
            eprintln!("{name} did not plan");
            return;
        };
        let most = out.plan.tasks_done;
        *ends.entry(most).or_default() += 1;
        makespans.push(out.plan.makespan_s);
        let log: Vec<String> = (most.saturating_sub(3)..=most)
            .map(|n| {
                let at = history.iter().find(|i| i.tasks_done >= n);
                format!("{n}@{:.1}", at.map_or(f64::NAN, |i| i.elapsed_ms))
            })
            .collect();
        println!(
            "seed {seed}: {} tasks {:.1} s, {} expansions, {:.1} ms; {}",
            out.plan.tasks_done,
            out.plan.makespan_s,
            out.plan.expansions,
            out.plan.elapsed_ms,
            log.join(" ")
        );
    }
    let runs = makespans.len().max(1) as f64;
    let mean_tasks = ends.iter().map(|(t, n)| (t * n) as f64).sum::<f64>() / runs;
    let mean_makespan = makespans.iter().sum::<f64>() / runs;
    let spread: Vec<String> = (ends.iter().rev())
        .map(|(t, n)| format!("{t} tasks x{n}"))
        .collect();
    println!(
        "{} seeds at {ms} ms: mean {mean_tasks:.2} tasks, {mean_makespan:.1} s; {}",
        makespans.len(),
        spread.join(", ")
    );
}

//! The anytime behaviour: the improvement phase beside the tree search keeps every
//! rule, improves in the spec's order, replays with one thread, plans large teams in
//! time and shows in `plan --json` and `--plot`.

use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use basestation::planner::builtin;
use basestation::planner::expected_state::expected_state;
use basestation::planner::model::Model;
use basestation::planner::random_team::{TeamConfig, generate};
use basestation::planner::scenario::{HelpRequest, Scenario};
use basestation::planner::validate::check_plan;
use basestation::{Action, Branching, Budget, CancelToken, Improvement, Plan, Planner};
use proptest::prelude::*;

use super::properties::small_scenario;

fn budget(ms: u64, threads: usize, seed: u64) -> Budget {
    Budget {
        time_limit: Duration::from_millis(ms),
        branching: Branching::Widening { max: usize::MAX },
        seed,
        threads,
        max_expansions: None,
    }
}

fn plan_with_history(s: &Scenario, b: &Budget) -> (Plan, Vec<Improvement>) {
    let (outcome, history) =
        Planner::plan_with_history(s, b, &CancelToken::new(), |_| {}).expect("valid scenario");
    (outcome.plan, history)
}

/// The two timed tests of the large team take turns, so neither measures the other.
static LARGE_TEAM: Mutex<()> = Mutex::new(());

fn big_team() -> Scenario {
    generate(&TeamConfig {
        name: "team-128-500".into(),
        seed: 1,
        agents: 128,
        tasks: 500,
        solo: false,
        energy: 2000.0,
        precedence: 0.05,
    })
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    #[test]
    fn every_plan_after_improvement_passes_the_validator(
        s in small_scenario(14, true),
        threads in 1usize..3,
        seed in 0u64..100,
    ) {
        // Expansions rather than time bound the one-thread runs, so the improvement
        // bursts between walk slices run here however slow the machine.
        let b = Budget {
            time_limit: Duration::from_millis(if threads == 1 { 5_000 } else { 40 }),
            max_expansions: (threads == 1).then_some(6_000),
            ..budget(0, threads, seed)
        };
        let (plan, history) = plan_with_history(&s, &b);
        let model = Model::new(&s).unwrap();
        let score = check_plan(&model, &plan).map_err(|e| TestCaseError::fail(e.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n")))?;
        prop_assert!((score.value - plan.value).abs() < 1e-9);
        if let Some(last) = history.last() {
            prop_assert_eq!(last.tasks_done, plan.tasks_done);
            prop_assert!((last.makespan_s - plan.makespan_s).abs() < 1e-6);
        }
    }

    #[test]
    fn one_thread_and_a_seed_replay_the_same_plan_and_improvements(
        s in small_scenario(14, true),
        seed in 0u64..100,
    ) {
        let b = Budget {
            time_limit: Duration::from_secs(20),
            max_expansions: Some(5_000),
            ..budget(0, 1, seed)
        };
        let run = || {
            let (mut plan, history) = plan_with_history(&s, &b);
            plan.elapsed_ms = 0.0;
            let trace: Vec<(usize, f64, f64)> =
                history.iter().map(|i| (i.tasks_done, i.value, i.makespan_s)).collect();
            (plan, trace)
        };
        prop_assert_eq!(run(), run());
    }
}

#[test]
fn an_energy_limited_case_improves_in_the_spec_order_and_never_trades_a_task_for_time() {
    let s = builtin::scenario("thesis-24").unwrap();
    let (plan, history) = plan_with_history(&s, &budget(400, 2, 3));
    assert!(plan.unassigned.iter().any(|u| u.reason.contains("energy")));
    for pair in history.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let better = b.value > a.value + 1e-9
            || ((b.value - a.value).abs() <= 1e-9 && b.makespan_s < a.makespan_s);
        assert!(better, "{b:?} is not better than {a:?}");
        assert!(b.elapsed_ms >= a.elapsed_ms);
    }
    let last = history.last().unwrap();
    assert_eq!((last.tasks_done, last.value), (plan.tasks_done, plan.value));
    assert!((last.makespan_s - plan.makespan_s).abs() < 1e-6);
    check_plan(&Model::new(&s).unwrap(), &plan).unwrap();
}

#[test]
fn an_emergency_replan_keeps_the_earliest_rescue_while_the_rest_improves() {
    let s = builtin::scenario("thesis-24").unwrap();
    let (first, _) = plan_with_history(&s, &budget(200, 2, 1));
    let mut mid = expected_state(&s, &first, first.makespan_s / 3.0);
    mid.state.help.push(HelpRequest {
        astronaut: "astronaut0".into(),
        kind: HelpRequest::EMERGENCY.into(),
    });
    let (replan, _) = plan_with_history(&mid, &budget(300, 2, 1));
    check_plan(&Model::new(&mid).unwrap(), &replan).unwrap();
    let astronaut = mid.agents.iter().find(|a| a.id == "astronaut0").unwrap();
    let earliest = (mid.agents.iter())
        .filter(|a| a.id != "astronaut0" && a.life_support)
        .map(|a| {
            (a.position[0] - astronaut.position[0]).hypot(a.position[1] - astronaut.position[1])
                / a.speed
        })
        .fold(f64::INFINITY, f64::min);
    let rescue = replan
        .actions
        .iter()
        .find(|a| matches!(a, Action::Rescue { .. }))
        .expect("a rescue");
    assert!((rescue.end_s() - earliest).abs() < 1e-5);
    assert_eq!(replan.rescue_arrival_s, Some(rescue.end_s()));
}

#[test]
fn a_team_of_128_with_500_tasks_gets_a_full_valid_plan_within_a_second() {
    let _turn = LARGE_TEAM.lock().unwrap_or_else(|e| e.into_inner());
    let s = big_team();
    let started = Instant::now();
    let (plan, history) = plan_with_history(&s, &budget(1000, 2, 1));
    let took = started.elapsed();
    let first_full = history.iter().find(|i| i.tasks_done == 500);
    assert_eq!(
        plan.tasks_done,
        500,
        "first full plan: {first_full:?}, unassigned: {:?}",
        plan.unassigned.first()
    );
    assert!(took < Duration::from_millis(1500), "took {took:?}");
    check_plan(&Model::new(&s).unwrap(), &plan).unwrap();
}

#[test]
fn the_time_limit_holds_for_a_team_of_128_including_compiling_the_model() {
    let _turn = LARGE_TEAM.lock().unwrap_or_else(|e| e.into_inner());
    let s = big_team();
    for (ms, threads) in [(1, 1), (1, 2), (10, 1), (10, 2), (100, 2)] {
        // The fastest of three: being descheduled by the tests beside it only ever
        // adds time. Generous for a debug build on a loaded machine: without the clock
        // checks in compiling, in each expansion and in each insertion a 1 ms call
        // took 400 ms and a 100 ms one 500 ms.
        let mut fastest = f64::INFINITY;
        for _ in 0..3 {
            let started = Instant::now();
            let (plan, _) = plan_with_history(&s, &budget(ms, threads, 1));
            fastest = fastest.min(started.elapsed().as_secs_f64() * 1e3);
            check_plan(&Model::new(&s).unwrap(), &plan).unwrap();
        }
        assert!(
            fastest < ms as f64 + 100.0,
            "{ms} ms, {threads} threads took {fastest:.1} ms"
        );
    }
}

fn basestation(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn plan_json_lists_the_improvements_and_check_plan_still_accepts_it() {
    let (ok, stdout, stderr) = basestation(&[
        "plan",
        "--scenario",
        "thesis-24",
        "--time-limit-ms",
        "150",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let log = v["improvements"].as_array().expect("an improvements list");
    assert!(!log.is_empty());
    let last = log.last().unwrap();
    assert_eq!(last["tasks_done"], v["tasks_done"]);
    assert_eq!(last["makespan_s"], v["makespan_s"]);
    for key in ["elapsed_ms", "tasks_done", "value", "makespan_s"] {
        assert!(log.iter().all(|i| i.get(key).is_some()), "missing {key}");
    }
    let dir = std::env::temp_dir().join(format!("basestation-anytime-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("plan.json");
    std::fs::write(&path, &stdout).unwrap();
    let (ok, out, err) = basestation(&[
        "check-plan",
        "--scenario",
        "thesis-24",
        "--plan",
        path.to_str().unwrap(),
    ]);
    assert!(ok && out.starts_with("valid:"), "{out}{err}");
    // A malformed log is refused rather than ignored.
    let broken = stdout.replacen("\"elapsed_ms\": ", "\"elapsed\": ", 2);
    std::fs::write(&path, broken).unwrap();
    let (ok, _, err) = basestation(&[
        "check-plan",
        "--scenario",
        "thesis-24",
        "--plan",
        path.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("improvements"), "{err}");
}

#[test]
fn the_plot_draws_quality_against_planning_time() {
    let dir = std::env::temp_dir().join(format!("basestation-quality-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("plan.svg");
    let (ok, _, stderr) = basestation(&[
        "plan",
        "--scenario",
        "thesis-24",
        "--time-limit-ms",
        "100",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert!(picture.contains("quality of the best plan against planning time"));
    assert!(picture.contains("planning time (ms)"));
}

#[test]
fn scenario_random_makes_large_and_coalition_free_teams_and_refuses_bad_sizes() {
    let (ok, json, err) = basestation(&[
        "scenario",
        "random",
        "--tasks",
        "50",
        "--agents",
        "6",
        "--solo",
        "--energy",
        "300",
        "--precedence",
        "0.1",
        "--json",
    ]);
    assert!(ok, "{err}");
    let s: Scenario = serde_json::from_str(&json).unwrap();
    assert_eq!((s.agents.len(), s.tasks.len()), (6, 50));
    assert!(s.tasks.iter().all(|t| t.competences.len() == 1));
    assert!(s.agents.iter().all(|a| a.energy == 300.0));
    let (ok, _, err) = basestation(&["scenario", "random", "--agents", "500"]);
    assert!(!ok && err.contains("agents must be 1 to 128"), "{err}");
}

#[test]
fn a_budget_short_enough_to_plan_on_the_calling_thread_still_reports_its_plan() {
    let s = builtin::scenario("thesis-24").unwrap();
    let short = budget(5, 2, 1);
    assert!(short.time_limit <= basestation::planner::INLINE_LIMIT);
    let caller = std::thread::current().id();
    let mut reported: Vec<Plan> = Vec::new();
    let outcome = Planner::plan(&s, &short, &CancelToken::new(), |p| {
        assert_eq!(std::thread::current().id(), caller);
        reported.push(p.clone());
    })
    .unwrap();
    assert!(outcome.plan.tasks_done > 0);
    assert_eq!(reported.last(), Some(&outcome.plan));
}

//! Unit tests of the improvement phase: its plans replay in the tree search and pass
//! the validator, coalitions start together, removals keep precedence, value ranks
//! before makespan.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use proptest::prelude::*;

use super::destroy::{Destroy, destroy};
use super::lns::{Halt, Lns, better};
use super::solution::{Context, Found, Scheduler};
use crate::planner::CancelToken;
use crate::planner::emergency;
use crate::planner::model::Model;
use crate::planner::plan::{Action, SearchStats, build_plan};
use crate::planner::random_team::{TeamConfig, generate};
use crate::planner::rng::SplitMix64;
use crate::planner::scenario::{AgentKind, AgentSpec, HelpRequest, Scenario, TaskSpec};
use crate::planner::search_state::Root;
use crate::planner::validate::check_plan;

static NEVER: AtomicBool = AtomicBool::new(false);

fn halt(cancel: &CancelToken) -> Halt<'_> {
    Halt {
        deadline: Instant::now() + Duration::from_secs(3600),
        stop: &NEVER,
        cancel,
    }
}

/// Checks `found` with the validator: it must pass and score what the search said.
fn assert_valid(model: &Model, roots: &[Root], found: &Found) {
    let plan = build_plan(
        model,
        &roots[found.root],
        &found.steps,
        SearchStats::default(),
    );
    let score = check_plan(model, &plan).unwrap_or_else(|e| {
        panic!(
            "{}",
            e.iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("\n")
        )
    });
    assert!((score.value - found.value).abs() < 1e-9);
    assert!((score.makespan_s - found.makespan).abs() < 1e-5);
}

/// Runs the improver for `steps` steps and checks every plan it finds.
fn improve_and_check(s: &Scenario, seed: u64, steps: usize) -> Option<(f64, f64)> {
    let model = Model::new(s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    let mut lns = Lns::new(&model, &roots, seed, halt(&cancel));
    let mut last: Option<(f64, f64)> = None;
    let mut check = |found: Found| {
        assert_valid(&model, &roots, &found);
        assert!(
            better(found.value, found.makespan, last),
            "{:?} after {last:?}",
            (found.value, found.makespan)
        );
        last = Some((found.value, found.makespan));
    };
    if let Some(found) = lns.construct() {
        check(found);
    }
    for _ in 0..steps {
        if let Some(found) = lns.step() {
            check(found);
        }
    }
    last
}

fn team(agents: usize, tasks: usize, solo: bool, energy: f64, seed: u64) -> Scenario {
    generate(&TeamConfig {
        name: "team".into(),
        seed,
        agents,
        tasks,
        solo,
        energy,
        precedence: 0.3,
    })
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn every_plan_the_improver_finds_passes_the_validator(
        agents in 1usize..7,
        tasks in 1usize..25,
        solo in any::<bool>(),
        energy in 20.0..400.0f64,
        seed in 0u64..1000,
        emergency in any::<bool>(),
        done in 0usize..3,
        disabled in 0usize..2,
    ) {
        let mut s = team(agents, tasks, solo, energy, seed);
        s.state.done = s.tasks.iter().take(done.min(tasks)).map(|t| t.id.clone()).collect();
        if agents > 2 {
            s.state.disabled = s.agents.iter().skip(1).take(disabled).map(|a| a.id.clone()).collect();
        }
        if emergency {
            s.state.help.push(HelpRequest {
                astronaut: s.agents[0].id.clone(),
                kind: HelpRequest::EMERGENCY.into(),
            });
        }
        s.validate("generated").unwrap();
        improve_and_check(&s, seed, 120);
    }
}

#[test]
fn a_plan_replays_to_the_same_steps_value_and_makespan() {
    let s = team(4, 24, false, 200.0, 7);
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    let mut lns = Lns::new(&model, &roots, 1, halt(&cancel));
    let found = lns.construct().expect("a first plan");
    let ctx = Context::new(&model, &roots, found.root, &|| false);
    let mut sched = Scheduler::default();
    let again = ctx.found(&ctx.solution(&found.steps, &mut sched)).unwrap();
    assert_eq!(again.steps, found.steps);
    assert_eq!((again.value, again.makespan), (found.value, found.makespan));
}

#[test]
fn coalition_members_arrive_first_and_start_together_at_the_latest_arrival() {
    // Two rovers far apart must sample together; a third task waits for the sample.
    let rover = |id: &str, x: f64, c: &str| AgentSpec {
        id: id.into(),
        kind: AgentKind::Rover,
        position: [x, 0.0],
        speed: 1.0,
        energy: 1000.0,
        energy_per_meter: 1.0,
        competences: vec![c.into()],
        life_support: false,
    };
    let task = |id: &str, x: f64, c: &[&str], after: &[&str]| TaskSpec {
        id: id.into(),
        kind: "SURVEY".into(),
        position: [x, 5.0],
        competences: c.iter().map(|c| c.to_string()).collect(),
        duration: 4.0,
        energy: 1.0,
        after: after.iter().map(|a| a.to_string()).collect(),
        approval: false,
        value: 1.0,
    };
    let s = Scenario {
        name: "pair".into(),
        seed: None,
        agents: vec![
            rover("near", 0.0, "DRILLING"),
            rover("far", 40.0, "STORAGE"),
        ],
        tasks: vec![
            task("sample", 0.0, &["DRILLING", "STORAGE"], &[]),
            task("store", 30.0, &["STORAGE"], &["sample"]),
        ],
        state: Default::default(),
    };
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    let mut lns = Lns::new(&model, &roots, 3, halt(&cancel));
    let found = lns.construct().expect("a first plan");
    let plan = build_plan(&model, &roots[0], &found.steps, SearchStats::default());
    check_plan(&model, &plan).unwrap();
    let sample = plan
        .actions
        .iter()
        .find(|a| a.task() == Some("sample"))
        .unwrap();
    assert!(matches!(sample, Action::Cooperate { .. }));
    // The far rover needs hypot(40, 5) s; the near one waits for it.
    assert!((sample.start_s() - 40f64.hypot(5.0)).abs() < 1e-5);
    let store = plan
        .actions
        .iter()
        .find(|a| a.task() == Some("store"))
        .unwrap();
    assert!(store.start_s() >= sample.end_s() - 1e-9);
}

#[test]
fn taking_a_task_out_takes_out_every_planned_task_that_waits_for_it() {
    let s = team(4, 30, true, 1000.0, 11);
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    let mut lns = Lns::new(&model, &roots, 1, halt(&cancel));
    let found = lns.construct().unwrap();
    let ctx = Context::new(&model, &roots, 0, &|| false);
    let mut sched = Scheduler::default();
    let mut rng = SplitMix64::new(5);
    for op in Destroy::ALL {
        let mut sol = ctx.solution(&found.steps, &mut sched);
        let removed = destroy(&ctx, &mut sol, op, 3, &mut rng);
        assert!(!removed.is_empty(), "{op:?} removed nothing");
        for (t, task) in model.tasks.iter().enumerate() {
            if sol.coalition[t] != 0 {
                assert!(
                    sol.prerequisites_met(&ctx, t),
                    "{op:?} left {} without its prerequisite",
                    task.id
                );
            }
        }
        let planned = sol.planned;
        assert!(sched.run(&ctx, &sol.routes, &sol.coalition, planned, &mut sol.timing));
    }
}

#[test]
fn value_ranks_before_makespan() {
    assert!(better(21.0, 150.0, Some((20.0, 90.0))));
    assert!(!better(20.0, 80.0, Some((21.0, 150.0))));
    assert!(better(21.0, 90.0, Some((21.0, 91.0))));
    assert!(!better(21.0, 91.0, Some((21.0, 91.0))));
}

#[test]
fn the_first_plan_by_insertion_does_every_task_of_a_large_roomy_team() {
    let s = team(128, 500, false, 2000.0, 1);
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    let mut lns = Lns::new(&model, &roots, 1, halt(&cancel));
    let found = lns.construct().expect("a first plan");
    assert_eq!(found.steps.len(), 500);
    assert_valid(&model, &roots, &found);
}

#[test]
fn the_improver_stops_inserting_when_told_to() {
    let s = team(128, 500, false, 2000.0, 1);
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    cancel.cancel();
    let mut lns = Lns::new(&model, &roots, 1, halt(&cancel));
    let started = Instant::now();
    let first = lns.construct();
    assert!(first.is_none_or(|f| f.steps.is_empty()));
    assert!(started.elapsed() < Duration::from_millis(200));
}

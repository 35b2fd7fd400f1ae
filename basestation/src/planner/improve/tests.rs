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

fn line_rover(id: &str, competence: &str, energy: f64) -> AgentSpec {
    AgentSpec {
        id: id.into(),
        kind: AgentKind::Rover,
        position: [0.0, 0.0],
        speed: 1.0,
        energy,
        energy_per_meter: 1.0,
        competences: vec![competence.into()],
        life_support: false,
    }
}

fn line_task(id: &str, x: f64, competences: &[&str]) -> TaskSpec {
    TaskSpec {
        id: id.into(),
        kind: "SURVEY".into(),
        position: [x, 0.0],
        competences: competences.iter().map(|c| c.to_string()).collect(),
        duration: 2.0,
        energy: 1.0,
        after: Vec::new(),
        approval: false,
        value: 1.0,
    }
}

#[test]
fn shortening_straightens_a_zigzag_and_the_coalition_partner_follows() {
    // Four samples on a line, each for both rovers together, planned in the order
    // 40, 10, 30, 20 m: 100 m each, where 40 m would do.
    let s = Scenario {
        name: "zigzag".into(),
        seed: None,
        agents: vec![
            line_rover("drill", "DRILLING", 1000.0),
            line_rover("store", "STORAGE", 1000.0),
        ],
        tasks: [40.0, 10.0, 30.0, 20.0]
            .iter()
            .enumerate()
            .map(|(i, &x)| line_task(&format!("s{i}"), x, &["DRILLING", "STORAGE"]))
            .collect(),
        state: Default::default(),
    };
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let cancel = CancelToken::new();
    let ctx = Context::new(&model, &roots, 0, &|| false);
    let mut sched = Scheduler::default();
    let both = model.tasks[0].coalitions[0];
    let steps: Vec<_> = (0..4).map(|t| (t, both)).collect();
    let sol = ctx.solution(&steps, &mut sched);
    let spent =
        |sol: &super::solution::Solution| 2000.0 - sol.timing.energy_left.iter().sum::<f64>();
    assert!((spent(&sol) - 2.0 * (100.0 + 4.0)).abs() < 1e-9);
    let mut lns = Lns::new(&model, &roots, 1, halt(&cancel));
    let short = lns.shorter(&sol).expect("a shorter plan");
    assert_eq!(short.routes[0], [1, 3, 2, 0]);
    assert_eq!(short.routes[1], short.routes[0]);
    assert!((spent(&short) - 2.0 * (40.0 + 4.0)).abs() < 1e-9);
    let found = ctx.found(&short).expect("the shorter plan replays");
    assert_eq!(found.value, 4.0);
    assert_valid(&model, &roots, &found);
    // Already as short as it gets.
    assert!(lns.shorter(&short).is_none());
}

#[test]
fn a_task_that_did_not_fit_goes_in_once_its_route_has_room() {
    use super::insert::{Criterion, Inserter};
    // 30 energy: the task at 10 m (11 with its own) leaves too little for the one
    // at -14 m on either side of it, but alone the one at -14 m fits.
    let s = Scenario {
        name: "room".into(),
        seed: None,
        agents: vec![line_rover("r", "DRILLING", 30.0)],
        tasks: vec![
            line_task("east", 10.0, &["DRILLING"]),
            line_task("west", -14.0, &["DRILLING"]),
        ],
        state: Default::default(),
    };
    let model = Model::new(&s).unwrap();
    let (roots, _) = emergency::roots(&model);
    let ctx = Context::new(&model, &roots, 0, &|| false);
    let mut sched = Scheduler::default();
    let mut rng = SplitMix64::new(1);
    let mut inserter = Inserter::default();
    let solo = model.tasks[0].coalitions[0];
    let mut sol = ctx.solution(&[(0, solo)], &mut sched);
    for _ in 0..2 {
        let fits = inserter.insert(
            &ctx,
            &mut sched,
            &mut sol,
            1,
            Criterion::Distance,
            0.0,
            &mut rng,
        );
        assert!(!fits);
    }
    sol.remove(0);
    let planned = sol.planned;
    assert!(sched.run(&ctx, &sol.routes, &sol.coalition, planned, &mut sol.timing));
    assert!(inserter.insert(
        &ctx,
        &mut sched,
        &mut sol,
        1,
        Criterion::Distance,
        0.0,
        &mut rng
    ));
    assert_eq!(sol.routes[0], [1]);
}

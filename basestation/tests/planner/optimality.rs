//! The planner with enough time finds the exhaustive optimum; the thesis's two-rover
//! case shows what the branching factor does.

use basestation::planner::builtin;
use basestation::planner::model::Model;
use basestation::planner::scenario::{AgentKind, AgentSpec, Scenario, TaskSpec};
use basestation::planner::validate::check_plan;
use basestation::{Branching, Plan};
use proptest::prelude::*;

use super::exhaustive::optimum;
use super::plan_exhaustively;
use super::properties::small_scenario;

fn assert_optimal(s: &Scenario, plan: &Plan) {
    let model = Model::new(s).unwrap();
    let (value, makespan) = optimum(&model);
    assert!(plan.exhausted, "{}: search did not finish", s.name);
    assert!(
        (plan.value - value).abs() < 1e-9,
        "{}: value {} vs optimum {value}",
        s.name,
        plan.value
    );
    assert!(
        (plan.makespan_s - makespan).abs() < 1e-5,
        "{}: makespan {} vs optimum {makespan}",
        s.name,
        plan.makespan_s
    );
    check_plan(&model, plan).unwrap();
}

#[test]
fn branching_one_gives_the_poor_two_rover_plan_and_two_the_optimal_one() {
    let s = builtin::scenario("thesis-two-rovers").unwrap();
    let narrow = plan_exhaustively(&s, Branching::Fixed(1), 5);
    let wide = plan_exhaustively(&s, Branching::Fixed(2), 5);
    assert_eq!((narrow.tasks_done, wide.tasks_done), (3, 3));
    assert!(narrow.exhausted && wide.exhausted);
    assert!(
        narrow.makespan_s > wide.makespan_s + 5.0,
        "branching 1: {} s, branching 2: {} s",
        narrow.makespan_s,
        wide.makespan_s
    );
    assert_optimal(&s, &wide);
    // The good plan: one rover does both near tasks, the other goes straight out.
    let far_task_by = wide
        .actions
        .iter()
        .find(|a| a.task() == Some("drill_c"))
        .map(|a| a.agents().to_vec())
        .unwrap();
    let near_by: Vec<Vec<String>> = wide
        .actions
        .iter()
        .filter(|a| matches!(a.task(), Some("drill_a" | "drill_b")))
        .map(|a| a.agents().to_vec())
        .collect();
    assert_eq!(near_by[0], near_by[1]);
    assert_ne!(near_by[0], far_task_by);
}

#[test]
fn the_base_case_and_the_field_case_are_planned_optimally() {
    for name in ["thesis-base", "field-7"] {
        let s = builtin::scenario(name).unwrap();
        let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 20);
        assert_eq!(plan.tasks_done, s.tasks.len(), "{name}");
        assert_optimal(&s, &plan);
    }
}

#[test]
fn a_nine_task_energy_limited_case_matches_the_exhaustive_optimum() {
    let mut s = builtin::generate(&builtin::GeneratorConfig {
        side_m: 40.0,
        energy: 60.0,
        ..builtin::GeneratorConfig::thesis_kind("nine", 9, 99)
    });
    s.agents.truncate(3);
    let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 25);
    assert!(plan.tasks_done < 9, "the case should be energy-limited");
    assert_optimal(&s, &plan);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn the_planner_finds_the_optimum_of_small_random_cases(s in small_scenario(6, false)) {
        let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 10);
        assert_optimal(&s, &plan);
    }
}

#[test]
fn one_thread_and_a_seed_give_the_same_plan_every_time() {
    let s = builtin::scenario("thesis-24").unwrap();
    let run = |seed| {
        let budget = basestation::Budget {
            time_limit: std::time::Duration::from_secs(20),
            branching: Branching::Fixed(4),
            seed,
            threads: 1,
            max_expansions: Some(20_000),
        };
        let mut plan =
            basestation::Planner::plan(&s, &budget, &basestation::CancelToken::new(), |_| {})
                .unwrap()
                .plan;
        plan.elapsed_ms = 0.0;
        plan
    };
    let first = run(5);
    assert_eq!(first.expansions, 20_000);
    assert_eq!(run(5), first);
}

#[test]
fn a_task_can_start_with_a_zero_length_prerequisite_listed_after_it() {
    // t0 needs t1 done; both take 0 s where the one agent stands, so both start at 0.
    let zero = |id: &str, after: &[&str]| TaskSpec {
        id: id.into(),
        kind: "MARK".into(),
        position: [0.0, 0.0],
        competences: Vec::new(),
        duration: 0.0,
        energy: 0.0,
        after: after.iter().map(|a| a.to_string()).collect(),
        approval: false,
        value: 1.0,
    };
    let s = Scenario {
        name: "zero-length-chain".into(),
        seed: None,
        agents: vec![AgentSpec {
            id: "rover0".into(),
            kind: AgentKind::Rover,
            position: [0.0, 0.0],
            speed: 1.0,
            energy: 10.0,
            energy_per_meter: 1.0,
            competences: Vec::new(),
            life_support: false,
        }],
        tasks: vec![zero("t0", &["t1"]), zero("t1", &[])],
        state: Default::default(),
    };
    let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 5);
    assert_eq!(plan.tasks_done, 2, "unassigned: {:?}", plan.unassigned);
    let order: Vec<&str> = plan.actions.iter().filter_map(|a| a.task()).collect();
    assert_eq!(order, ["t1", "t0"]);
    assert_optimal(&s, &plan);
}

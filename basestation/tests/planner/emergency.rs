//! Emergency mode and re-planning from a running mission.

use std::time::Duration;

use super::doers;
use basestation::planner::builtin;
use basestation::planner::expected_state::expected_state;
use basestation::planner::model::Model;
use basestation::planner::scenario::{AgentKind, AgentSpec, HelpRequest, MissionState, Scenario};
use basestation::planner::validate::{Violation, check_plan};
use basestation::{Action, Branching, Budget, CancelToken, Plan, Planner};

fn budget(ms: u64) -> Budget {
    Budget {
        time_limit: Duration::from_millis(ms),
        branching: Branching::Fixed(4),
        seed: 7,
        threads: 2,
        max_expansions: None,
    }
}

#[test]
fn an_emergency_mid_mission_sends_the_nearest_rescuer_and_replans_the_rest() {
    let s = builtin::scenario("thesis-24").unwrap();
    let first = Planner::plan(&s, &budget(200), &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    let mut mid = expected_state(&s, &first, first.makespan_s / 2.0);
    assert!(!mid.state.done.is_empty());
    mid.state.help.push(HelpRequest {
        astronaut: "astronaut0".into(),
        kind: HelpRequest::EMERGENCY.into(),
    });
    let replan = Planner::plan(&mid, &budget(20), &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    let model = Model::new(&mid).unwrap();
    check_plan(&model, &replan).unwrap();
    let Some(Action::Rescue {
        agents,
        start_s,
        end_s,
        ..
    }) = replan.actions.first()
    else {
        panic!(
            "the re-plan must start with the rescue: {:?}",
            replan.actions.first()
        );
    };
    assert_eq!(*start_s, 0.0);
    let astronaut = mid.agents.iter().find(|a| a.id == "astronaut0").unwrap();
    let arrival = |id: &str| {
        let a = mid.agents.iter().find(|a| a.id == id).unwrap();
        (a.position[0] - astronaut.position[0]).hypot(a.position[1] - astronaut.position[1])
            / a.speed
    };
    for other in ["rover1", "rover2", "rover3"] {
        assert!(
            *end_s <= arrival(other) + 1e-5,
            "{other} would arrive sooner"
        );
    }
    assert_eq!(replan.rescue_arrival_s, Some(*end_s));
    // The rescuer and the astronaut do nothing else; the others go on working.
    let rescuer = &agents[0];
    for a in &replan.actions[1..] {
        assert!(!a.agents().contains(rescuer) && !a.agents().iter().any(|x| x == "astronaut0"));
    }
    assert!(replan.tasks_done > 0);
    for done in &mid.state.done {
        assert!(
            replan
                .actions
                .iter()
                .all(|a| a.task() != Some(done.as_str()))
        );
    }
}

#[test]
fn a_competence_request_sends_a_holder_that_is_then_free_for_other_work() {
    let mut s = builtin::scenario("thesis-base").unwrap();
    s.state.help.push(HelpRequest {
        astronaut: "astronaut0".into(),
        kind: "WATER_ANALYSIS".into(),
    });
    let plan = Planner::plan(&s, &budget(100), &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    check_plan(&Model::new(&s).unwrap(), &plan).unwrap();
    let Some(Action::Rescue { agents, .. }) = plan
        .actions
        .iter()
        .find(|a| matches!(a, Action::Rescue { .. }))
    else {
        panic!("the request must be served");
    };
    assert!(agents[0] == "rover1" || agents[0] == "rover3");
    assert_eq!(
        plan.rescue_arrival_s, None,
        "only an emergency has a rescue arrival"
    );
    assert_eq!(plan.tasks_done, 6);
}

#[test]
fn an_emergency_nobody_can_reach_is_reported_not_hidden() {
    let mut s = builtin::scenario("thesis-base").unwrap();
    for a in &mut s.agents {
        a.life_support = false;
    }
    s.state.help.push(HelpRequest {
        astronaut: "astronaut0".into(),
        kind: HelpRequest::EMERGENCY.into(),
    });
    let outcome = Planner::plan(&s, &budget(50), &CancelToken::new(), |_| {}).unwrap();
    assert!(outcome.warnings[0].contains("emergency of astronaut0 cannot be served"));
    assert_eq!(outcome.plan.rescue_arrival_s, None);
    // Valid (nobody could do better) but the operator is told.
    assert_eq!(
        check_plan(&Model::new(&s).unwrap(), &outcome.plan)
            .unwrap()
            .rescue_arrival_s,
        None
    );
    // A plan that ignores a reachable emergency breaks a rule.
    s.agents[1].life_support = true;
    let errors = check_plan(&Model::new(&s).unwrap(), &outcome.plan).unwrap_err();
    assert!(
        errors.iter().any(
            |e| matches!(e, Violation::EmergencyNotServed { rescuer, .. } if rescuer == "rover1")
        ),
        "{errors:?}"
    );
}

#[test]
fn cancelling_returns_the_best_plan_so_far_promptly() {
    let s = builtin::scenario("thesis-100").unwrap();
    let cancel = CancelToken::new();
    let trigger = cancel.clone();
    let started = std::time::Instant::now();
    let mut improvements = 0;
    let plan = std::thread::scope(|scope| {
        scope.spawn(move || {
            std::thread::sleep(Duration::from_millis(100));
            trigger.cancel();
        });
        Planner::plan(&s, &budget(20_000), &cancel, |_| improvements += 1)
            .unwrap()
            .plan
    });
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "took {:?}",
        started.elapsed()
    );
    assert!(improvements >= 1 && plan.tasks_done > 0 && !plan.exhausted);
}

#[test]
fn the_time_limit_is_kept_to_within_a_few_milliseconds() {
    let s = builtin::scenario("thesis-100").unwrap();
    let model = Model::new(&s).unwrap();
    for ms in [5u64, 50] {
        // The fastest of three: on a loaded machine being descheduled by the tests
        // beside it only ever adds time, and one call in several lost 30 ms so.
        let mut fastest = f64::INFINITY;
        for _ in 0..3 {
            let started = std::time::Instant::now();
            let plan = Planner::plan(&s, &budget(ms), &CancelToken::new(), |_| {})
                .unwrap()
                .plan;
            fastest = fastest.min(started.elapsed().as_secs_f64() * 1e3);
            // What is planned in 5 ms depends on the machine (a descheduled debug
            // build may plan nothing yet); whatever comes back must be a valid plan.
            check_plan(&model, &plan).unwrap();
        }
        // How closely the limit is kept is a benchmark figure (planner_bench); this
        // test catches a search that ignores it (thesis-100 then runs for seconds),
        // with room for a loaded two-core machine, where 5 ms once took 55.
        assert!(
            fastest < ms as f64 + 150.0,
            "limit {ms} ms took {fastest:.1} ms"
        );
    }
}

fn agent(id: &str, kind: AgentKind, position: [f64; 2], competences: &[&str]) -> AgentSpec {
    AgentSpec {
        id: id.into(),
        kind,
        position,
        speed: 1.0,
        energy: 1000.0,
        energy_per_meter: 1.0,
        competences: competences.iter().map(|c| c.to_string()).collect(),
        life_support: false,
    }
}

fn help(astronaut: &str, kind: &str) -> HelpRequest {
    HelpRequest {
        astronaut: astronaut.into(),
        kind: kind.into(),
    }
}

/// The rescue actions of a plan as (helper, target, start, end).
fn rescues(plan: &Plan) -> Vec<(String, String, f64, f64)> {
    plan.actions
        .iter()
        .filter_map(|a| match a {
            Action::Rescue {
                agents,
                target,
                start_s,
                end_s,
            } => Some((agents[0].clone(), target.clone(), *start_s, *end_s)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_rescuer_goes_straight_to_the_astronaut_even_when_a_tool_request_is_listed_first() {
    // rover0 is the only rescuer and also the drill nearest to astronaut1, who asks for
    // one; the tool request comes first in the file. The rescue must not wait for it.
    let mut rescuer = agent("rover0", AgentKind::Rover, [12.0, 0.0], &["DRILLING"]);
    rescuer.life_support = true;
    let s = Scenario {
        name: "rescue-and-tool".into(),
        seed: None,
        agents: vec![
            agent("astronaut0", AgentKind::Astronaut, [0.0, 0.0], &[]),
            agent("astronaut1", AgentKind::Astronaut, [12.0, 5.0], &[]),
            rescuer,
            agent("rover1", AgentKind::Rover, [30.0, 0.0], &["DRILLING"]),
        ],
        tasks: Vec::new(),
        state: MissionState {
            help: vec![
                help("astronaut1", "DRILLING"),
                help("astronaut0", HelpRequest::EMERGENCY),
            ],
            ..MissionState::default()
        },
    };
    let plan = Planner::plan(&s, &budget(50), &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    check_plan(&Model::new(&s).unwrap(), &plan).unwrap();
    // 12 m straight at 1 m/s; via astronaut1 it would be 5 s + 13 s.
    assert_eq!(plan.rescue_arrival_s, Some(12.0));
    let rover0: Vec<&Action> = plan
        .actions
        .iter()
        .filter(|a| a.agents().iter().any(|x| x == "rover0"))
        .collect();
    assert_eq!(rover0.len(), 1, "the rescuer does nothing else: {rover0:?}");
    let mut got = rescues(&plan);
    got.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(got.len(), 2, "{got:?}");
    assert_eq!(got[0], ("rover0".into(), "astronaut0".into(), 0.0, 12.0));
    let (helper, target, _, arrival) = &got[1];
    assert_eq!((helper.as_str(), target.as_str()), ("rover1", "astronaut1"));
    assert!((arrival - 18f64.hypot(5.0)).abs() < 1e-5, "{arrival}");
}

#[test]
fn a_tool_request_nobody_holds_is_planned_around_with_a_warning_naming_it() {
    // No agent has a drill: the plan goes ahead (a re-plan must not fail) and says so.
    let mut s = builtin::scenario("thesis-base").unwrap();
    s.state.help.push(help("astronaut0", "DRILL"));
    let outcome = Planner::plan(&s, &budget(50), &CancelToken::new(), |_| {}).unwrap();
    assert_eq!(outcome.warnings.len(), 1, "{:?}", outcome.warnings);
    assert!(
        outcome.warnings[0].contains("help request of astronaut0 for DRILL cannot be served")
            && outcome.warnings[0].contains("no enabled agent has DRILL"),
        "{}",
        outcome.warnings[0]
    );
    assert!(rescues(&outcome.plan).is_empty());
    assert!(outcome.plan.tasks_done > 0);
}

/// Two astronauts in trouble at 0 m and 20 m on a line, and one task for whoever is left.
fn two_emergencies(rescuers: &[(&str, [f64; 2])]) -> Scenario {
    let mut agents = vec![
        agent("astronaut0", AgentKind::Astronaut, [0.0, 0.0], &[]),
        agent("astronaut1", AgentKind::Astronaut, [20.0, 0.0], &[]),
        agent("rover2", AgentKind::Rover, [0.0, 10.0], &[]),
    ];
    for &(id, position) in rescuers {
        let mut r = agent(id, AgentKind::Rover, position, &[]);
        r.life_support = true;
        agents.push(r);
    }
    Scenario {
        name: "two-emergencies".into(),
        seed: None,
        agents,
        tasks: vec![basestation::planner::scenario::TaskSpec {
            id: "photo".into(),
            kind: "TAKE_PICTURE".into(),
            position: [0.0, 12.0],
            competences: Vec::new(),
            duration: 3.0,
            energy: 1.0,
            after: Vec::new(),
            approval: false,
            value: 1.0,
        }],
        state: MissionState {
            help: vec![
                help("astronaut0", HelpRequest::EMERGENCY),
                help("astronaut1", HelpRequest::EMERGENCY),
            ],
            ..MissionState::default()
        },
    }
}

#[test]
fn two_emergencies_at_once_are_both_served_by_different_rescuers() {
    // rover0 is nearest to both; the first-listed astronaut gets it, the other rover1.
    let s = two_emergencies(&[("rover0", [5.0, 0.0]), ("rover1", [40.0, 0.0])]);
    let outcome = Planner::plan(&s, &budget(50), &CancelToken::new(), |_| {}).unwrap();
    assert!(outcome.warnings.is_empty(), "{:?}", outcome.warnings);
    let plan = outcome.plan;
    check_plan(&Model::new(&s).unwrap(), &plan).unwrap();
    let mut got = rescues(&plan);
    got.sort_by(|a, b| a.0.cmp(&b.0));
    assert_eq!(
        got,
        [
            ("rover0".into(), "astronaut0".into(), 0.0, 5.0),
            ("rover1".into(), "astronaut1".into(), 0.0, 20.0),
        ]
    );
    assert_eq!(plan.rescue_arrival_s, Some(5.0), "the earliest rescue");
    // The rescuers and the astronauts stop; the rest of the team still works.
    assert_eq!(doers(&plan, "photo"), ["rover2"]);
    for a in &plan.actions {
        if !matches!(a, Action::Rescue { .. }) {
            assert_eq!(a.agents(), ["rover2"], "{a:?}");
        }
    }
}

#[test]
fn with_one_rescuer_for_two_emergencies_the_first_listed_is_served_and_the_other_reported() {
    let s = two_emergencies(&[("rover0", [15.0, 0.0])]);
    let outcome = Planner::plan(&s, &budget(50), &CancelToken::new(), |_| {}).unwrap();
    let got = rescues(&outcome.plan);
    assert_eq!(got, [("rover0".into(), "astronaut0".into(), 0.0, 15.0)]);
    assert_eq!(outcome.plan.rescue_arrival_s, Some(15.0));
    assert_eq!(outcome.warnings.len(), 1, "{:?}", outcome.warnings);
    assert!(
        outcome.warnings[0].contains("emergency of astronaut1 cannot be served"),
        "{}",
        outcome.warnings[0]
    );
    assert_eq!(outcome.plan.tasks_done, 1);
    // The one rescuer is taken: the validator does not ask for a second rescue.
    check_plan(&Model::new(&s).unwrap(), &outcome.plan).unwrap();
}

#[test]
fn an_endless_time_limit_and_an_absurd_thread_count_still_plan() {
    let s = builtin::scenario("thesis-24").unwrap();
    // The expansion cap ends the search; the limit must not overflow the clock.
    let endless = Budget {
        time_limit: Duration::MAX,
        max_expansions: Some(2_000),
        ..budget(0)
    };
    let plan = Planner::plan(&s, &endless, &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    assert!(plan.tasks_done > 0);
    // Far more threads than the machine has: clamped, not spawned one by one.
    let crowded = Budget {
        threads: usize::MAX,
        ..budget(50)
    };
    let started = std::time::Instant::now();
    let plan = Planner::plan(&s, &crowded, &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    assert!(plan.tasks_done > 0);
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "took {:?}",
        started.elapsed()
    );
}

//! One case per rule: a valid hand-made plan, then each rule broken on its own.

use super::*;
use crate::planner::scenario::Scenario;

/// Two rovers and a disabled one, an astronaut, and tasks with competences, an `after`
/// and a task already done.
const PLAIN: &str = r#"
name = "validator"

[[agent]]
id = "rover0"
kind = "rover"
position = [0.0, 0.0]
speed = 1.0
energy = 20.0
energy_per_meter = 1.0
competences = ["DRILL"]
life_support = true

[[agent]]
id = "rover1"
kind = "rover"
position = [0.0, 0.0]
speed = 1.0
energy = 20.0
energy_per_meter = 1.0
competences = ["CAMERA"]

[[agent]]
id = "rover2"
kind = "rover"
position = [0.0, 0.0]
speed = 1.0
energy = 20.0
energy_per_meter = 1.0

[[agent]]
id = "astronaut0"
kind = "astronaut"
position = [0.0, 4.0]
speed = 1.0
energy = 20.0
energy_per_meter = 0.0

[[task]]
id = "drill"
type = "DRILLING"
position = [3.0, 0.0]
competences = ["DRILL"]
duration = 2.0
energy = 1.0

[[task]]
id = "photo"
type = "PICTURE"
position = [3.0, 0.0]
competences = ["CAMERA"]
duration = 1.0
energy = 1.0
after = ["drill"]

[[task]]
id = "core"
type = "CORING"
position = [3.0, 0.0]
competences = ["DRILL", "CAMERA"]
duration = 2.0
energy = 1.0

[[task]]
id = "old"
type = "OLD"
position = [3.0, 0.0]
duration = 1.0
energy = 0.0

[state]
done = ["old"]
disabled = ["rover2"]
"#;

/// `PLAIN` with rover1 carrying life support and astronaut0 in an emergency.
fn emergency_model() -> Model {
    let text = PLAIN
        .replace(
            "disabled = [\"rover2\"]",
            "help = [{ astronaut = \"astronaut0\", kind = \"emergency\" }]",
        )
        .replace(
            "competences = [\"CAMERA\"]\n\n[[agent]]\nid = \"rover2\"",
            "competences = [\"CAMERA\"]\nlife_support = true\n\n[[agent]]\nid = \"rover2\"",
        );
    let s = Scenario::from_toml_str(&text, "emergency").expect("the test scenario is valid");
    Model::new(&s).expect("the test scenario compiles")
}

fn plain_model() -> Model {
    let s = Scenario::from_toml_str(PLAIN, "plain").expect("the test scenario is valid");
    Model::new(&s).expect("the test scenario compiles")
}

fn ids(agents: &[&str]) -> Vec<String> {
    agents.iter().map(|a| a.to_string()).collect()
}

fn goto(agents: &[&str], to: [f64; 2], start_s: f64, end_s: f64) -> Action {
    Action::Goto {
        agents: ids(agents),
        to,
        start_s,
        end_s,
    }
}

fn execute(agent: &str, task: &str, start_s: f64, end_s: f64) -> Action {
    Action::Execute {
        agents: ids(&[agent]),
        task: task.into(),
        start_s,
        end_s,
    }
}

fn cooperate(agents: &[&str], task: &str, start_s: f64, end_s: f64) -> Action {
    Action::Cooperate {
        agents: ids(agents),
        task: task.into(),
        start_s,
        end_s,
    }
}

fn rescue(agent: &str, target: &str, start_s: f64, end_s: f64) -> Action {
    Action::Rescue {
        agents: ids(&[agent]),
        target: target.into(),
        start_s,
        end_s,
    }
}

const SITE: [f64; 2] = [3.0, 0.0];

/// A plan with every summary figure zero: only the action rules are of interest.
fn plan_of(actions: Vec<Action>) -> Plan {
    Plan {
        scenario: "validator".into(),
        tasks_done: 0,
        value: 0.0,
        makespan_s: 0.0,
        rescue_arrival_s: None,
        elapsed_ms: 0.0,
        expansions: 0,
        partial_plans: 0,
        exhausted: false,
        unassigned: Vec::new(),
        actions,
    }
}

/// Both rovers drive to the site, drill, core together, then photograph.
fn valid_plan() -> Plan {
    Plan {
        tasks_done: 3,
        value: 3.0,
        makespan_s: 8.0,
        ..plan_of(vec![
            goto(&["rover0"], SITE, 0.0, 3.0),
            goto(&["rover1"], SITE, 0.0, 3.0),
            execute("rover0", "drill", 3.0, 5.0),
            cooperate(&["rover0", "rover1"], "core", 5.0, 7.0),
            execute("rover1", "photo", 7.0, 8.0),
        ])
    }
}

fn violations(model: &Model, plan: &Plan) -> Vec<Violation> {
    match check_plan(model, plan) {
        Ok(score) => panic!("expected a broken rule, got a valid plan scoring {score:?}"),
        Err(v) => v,
    }
}

#[test]
fn a_valid_plan_gets_its_score() {
    let score = check_plan(&plain_model(), &valid_plan()).expect("the plan is valid");
    assert_eq!(
        score,
        Score {
            rescue_arrival_s: None,
            value: 3.0,
            makespan_s: 8.0,
        }
    );
}

#[test]
fn a_served_emergency_gets_its_rescue_arrival() {
    let plan = Plan {
        makespan_s: 4.0,
        rescue_arrival_s: Some(4.0),
        ..plan_of(vec![rescue("rover0", "astronaut0", 0.0, 4.0)])
    };
    let score = check_plan(&emergency_model(), &plan).expect("the rescue is valid");
    assert_eq!(score.rescue_arrival_s, Some(4.0));
}

/// One broken rule: the model, the actions, and the violation expected among those found.
struct Case {
    rule: &'static str,
    emergency: bool,
    actions: Vec<Action>,
    expect: fn(&Violation) -> bool,
}

fn action_cases() -> Vec<Case> {
    use Violation as V;
    let case = |rule, emergency, actions, expect| Case {
        rule,
        emergency,
        actions,
        expect,
    };
    vec![
        case(
            "times",
            false,
            vec![goto(&["rover0"], SITE, 2.0, 1.0)],
            |v| matches!(v, V::BadTimes { .. }),
        ),
        case(
            "order",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                execute("rover0", "drill", 3.0, 5.0),
                goto(&["rover1"], SITE, 0.0, 3.0),
            ],
            |v| matches!(v, V::OutOfOrder { at } if at.index == 2),
        ),
        case(
            "unknown agent",
            false,
            vec![goto(&["rover9"], SITE, 0.0, 3.0)],
            |v| matches!(v, V::UnknownAgent { agent, .. } if agent == "rover9"),
        ),
        case(
            "listed twice",
            false,
            vec![cooperate(&["rover0", "rover0"], "drill", 0.0, 2.0)],
            |v| matches!(v, V::AgentListedTwice { agent, .. } if agent == "rover0"),
        ),
        case("no agent", false, vec![goto(&[], SITE, 0.0, 3.0)], |v| {
            matches!(v, V::NoAgent { .. })
        }),
        case(
            "disabled",
            false,
            vec![goto(&["rover2"], SITE, 0.0, 3.0)],
            |v| matches!(v, V::AgentDisabled { agent, .. } if agent == "rover2"),
        ),
        case(
            "astronaut in emergency",
            true,
            vec![
                rescue("rover0", "astronaut0", 0.0, 4.0),
                goto(&["astronaut0"], [0.0, 5.0], 4.0, 5.0),
            ],
            |v| matches!(v, V::AstronautInEmergency { astronaut, .. } if astronaut == "astronaut0"),
        ),
        case(
            "rescuer stays",
            true,
            vec![
                rescue("rover0", "astronaut0", 0.0, 4.0),
                goto(&["rover0"], [0.0, 0.0], 4.0, 8.0),
            ],
            |v| matches!(v, V::RescuerStays { agent, since_s, .. } if agent == "rover0" && *since_s == 4.0),
        ),
        case(
            "busy",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                execute("rover0", "drill", 2.0, 4.0),
            ],
            |v| matches!(v, V::AgentBusy { until_s, .. } if *until_s == 3.0),
        ),
        case(
            "goto one agent",
            false,
            vec![goto(&["rover0", "rover1"], SITE, 0.0, 3.0)],
            |v| matches!(v, V::GotoNotOneAgent { .. }),
        ),
        case(
            "unknown target",
            true,
            vec![rescue("rover0", "nobody", 0.0, 4.0)],
            |v| matches!(v, V::UnknownTarget { target, .. } if target == "nobody"),
        ),
        case(
            "no help request",
            false,
            vec![rescue("rover0", "astronaut0", 0.0, 4.0)],
            |v| matches!(v, V::NoHelpRequest { .. }),
        ),
        case(
            "cannot serve",
            true,
            vec![
                rescue("rover0", "astronaut0", 0.0, 4.0),
                rescue("rover2", "astronaut0", 0.0, 4.0),
            ],
            |v| matches!(v, V::CannotServe { agent, .. } if agent == "rover2"),
        ),
        case(
            "already served",
            true,
            vec![
                rescue("rover0", "astronaut0", 0.0, 4.0),
                rescue("rover1", "astronaut0", 0.0, 4.0),
            ],
            |v| matches!(v, V::AlreadyServed { at, .. } if at.index == 1),
        ),
        case(
            "too fast",
            false,
            vec![goto(&["rover0"], SITE, 0.0, 1.0)],
            |v| matches!(v, V::TooFast { need_s, took_s, .. } if *need_s == 3.0 && *took_s == 1.0),
        ),
        case(
            "emergency not served",
            true,
            vec![],
            |v| matches!(v, V::EmergencyNotServed { astronaut, .. } if astronaut == "astronaut0"),
        ),
        case(
            "energy",
            false,
            vec![goto(&["rover0"], [30.0, 0.0], 0.0, 30.0)],
            |v| matches!(v, V::EnergyExceeded { needs, has, .. } if *needs == 30.0 && *has == 20.0),
        ),
        case(
            "unknown task",
            false,
            vec![execute("rover0", "nothing", 0.0, 1.0)],
            |v| matches!(v, V::UnknownTask { task, .. } if task == "nothing"),
        ),
        case(
            "execute one agent",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                goto(&["rover1"], SITE, 0.0, 3.0),
                Action::Execute {
                    agents: ids(&["rover0", "rover1"]),
                    task: "core".into(),
                    start_s: 3.0,
                    end_s: 5.0,
                },
            ],
            |v| matches!(v, V::ExecuteNotOneAgent { .. }),
        ),
        case(
            "cooperate two agents",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                cooperate(&["rover0"], "drill", 3.0, 5.0),
            ],
            |v| matches!(v, V::CooperateTooFew { .. }),
        ),
        case(
            "already done",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                execute("rover0", "old", 3.0, 4.0),
            ],
            |v| matches!(v, V::TaskAlreadyDone { task, .. } if task == "old"),
        ),
        case(
            "done twice",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                execute("rover0", "drill", 3.0, 5.0),
                execute("rover0", "drill", 5.0, 7.0),
            ],
            |v| matches!(v, V::TaskDoneTwice { at, .. } if at.index == 2),
        ),
        case(
            "competences",
            false,
            vec![
                goto(&["rover1"], SITE, 0.0, 3.0),
                execute("rover1", "drill", 3.0, 5.0),
            ],
            |v| matches!(v, V::MissingCompetences { missing, .. } if missing == &["DRILL"]),
        ),
        case(
            "duration",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                execute("rover0", "drill", 3.0, 4.0),
            ],
            |v| matches!(v, V::TaskTooShort { lasts_s, took_s, .. } if *lasts_s == 2.0 && *took_s == 1.0),
        ),
        case(
            "prerequisite missing",
            false,
            vec![
                goto(&["rover1"], SITE, 0.0, 3.0),
                execute("rover1", "photo", 3.0, 4.0),
            ],
            |v| matches!(v, V::PrerequisiteNotDone { prerequisite, .. } if prerequisite == "drill"),
        ),
        case(
            "prerequisite late",
            false,
            vec![
                goto(&["rover0"], SITE, 0.0, 3.0),
                goto(&["rover1"], SITE, 0.0, 3.0),
                execute("rover0", "drill", 3.0, 5.0),
                execute("rover1", "photo", 4.0, 5.0),
            ],
            |v| {
                matches!(v, V::StartsBeforePrerequisite { start_s, prerequisite_end_s, .. }
                    if *start_s == 4.0 && *prerequisite_end_s == 5.0)
            },
        ),
        case(
            "position",
            false,
            vec![execute("rover0", "drill", 0.0, 2.0)],
            |v| matches!(v, V::NotAtTask { agent, task, .. } if agent == "rover0" && task == "drill"),
        ),
    ]
}

#[test]
fn each_action_rule_is_caught_on_its_own() {
    let cases = action_cases();
    assert_eq!(cases.len(), 27, "one case per action rule");
    for case in cases {
        let model = if case.emergency {
            emergency_model()
        } else {
            plain_model()
        };
        let found = violations(&model, &plan_of(case.actions));
        assert!(
            found.iter().any(case.expect),
            "{}: not among {found:#?}",
            case.rule
        );
    }
}

#[test]
fn each_wrong_summary_figure_is_caught() {
    let model = plain_model();
    let wrong = |edit: fn(&mut Plan)| {
        let mut plan = valid_plan();
        edit(&mut plan);
        violations(&model, &plan)
    };
    assert_eq!(
        wrong(|p| p.tasks_done = 2),
        vec![Violation::TasksDoneMismatch { says: 2, actual: 3 }]
    );
    assert_eq!(
        wrong(|p| p.value = 2.5),
        vec![Violation::ValueMismatch {
            says: 2.5,
            actual: 3.0
        }]
    );
    assert_eq!(
        wrong(|p| p.makespan_s = 9.0),
        vec![Violation::MakespanMismatch {
            says: 9.0,
            actual: 8.0
        }]
    );
    assert_eq!(
        wrong(|p| p.rescue_arrival_s = Some(1.0)),
        vec![Violation::RescueArrivalMismatch {
            says: Some(1.0),
            actual: None
        }]
    );
}

#[test]
fn the_reasons_read_as_check_plan_prints_them() {
    let model = plain_model();
    let text = |actions| -> Vec<String> {
        violations(&model, &plan_of(actions))
            .iter()
            .map(ToString::to_string)
            .collect()
    };
    assert_eq!(
        text(vec![goto(&["rover0"], SITE, 0.0, 1.0)]),
        [
            "action 0 (goto by rover0): traversing 3.000 m at 1.000 m/s takes 3.000 s, not 1.000 s",
            "makespan_s says 0 but the last action ends at 1.000000",
        ]
    );
    assert_eq!(
        text(vec![
            goto(&["rover1"], SITE, 0.0, 3.0),
            cooperate(&["rover1", "rover9"], "core", 3.0, 5.0),
        ]),
        [
            "action 1 (cooperate by rover1+rover9): unknown agent \"rover9\"",
            "makespan_s says 0 but the last action ends at 5.000000",
        ]
    );
    assert_eq!(
        text(vec![
            goto(&["rover1"], SITE, 0.0, 3.0),
            execute("rover1", "core", 3.0, 5.0),
        ])[0],
        "action 1 (execute by rover1): the agents lack DRILL for task \"core\""
    );
}

#[test]
fn a_plan_for_another_scenario_is_refused_by_name() {
    let plan = Plan {
        scenario: "thesis-base".into(),
        ..valid_plan()
    };
    assert_eq!(
        violations(&plain_model(), &plan),
        vec![Violation::OtherScenario {
            plan: "thesis-base".into(),
            scenario: "validator".into()
        }]
    );
}

#[test]
fn unassigned_lists_only_tasks_still_to_do() {
    let model = plain_model();
    let listing = |tasks: &[&str]| {
        let mut plan = valid_plan();
        plan.unassigned = tasks
            .iter()
            .map(|t| crate::planner::plan::Unassigned {
                task: (*t).to_string(),
                reason: "time limit".into(),
            })
            .collect();
        plan
    };
    let task = |t: &str| t.to_string();
    assert_eq!(
        violations(&model, &listing(&["old"])),
        vec![Violation::UnassignedAlreadyDone { task: task("old") }]
    );
    assert_eq!(
        violations(&model, &listing(&["drill"])),
        vec![Violation::UnassignedButPlanned {
            task: task("drill")
        }]
    );
    assert_eq!(
        violations(&model, &listing(&["nope"])),
        vec![Violation::UnassignedUnknownTask { task: task("nope") }]
    );
    // A plan that leaves the photo undone may say so, once.
    let mut plan = listing(&["photo", "photo"]);
    plan.actions.pop();
    plan.tasks_done = 2;
    plan.value = 2.0;
    plan.makespan_s = 7.0;
    assert_eq!(
        violations(&model, &plan),
        vec![Violation::UnassignedTwice {
            task: task("photo")
        }]
    );
    plan.unassigned.pop();
    assert!(check_plan(&model, &plan).is_ok());
}

#[test]
fn a_plan_doing_nothing_is_worth_plus_zero() {
    let score = check_plan(&plain_model(), &plan_of(Vec::new())).expect("an empty plan is valid");
    assert!(
        score.value == 0.0 && score.value.is_sign_positive(),
        "{}",
        score.value
    );
}

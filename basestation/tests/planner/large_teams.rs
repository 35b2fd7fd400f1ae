//! Teams past 64 agents: every agent index up to the model's limit takes part in
//! coalitions, a team over the limit is refused with a reason, and many holders of the
//! same competences do not blow the time limit.

use std::time::{Duration, Instant};

use basestation::planner::scenario::{AgentKind, AgentSpec, TaskSpec};
use basestation::{Branching, Budget, CancelToken, Planner, Scenario};

use super::{doers, plan_exhaustively};

fn rover(i: usize, competences: &[&str]) -> AgentSpec {
    AgentSpec {
        id: format!("r{i}"),
        kind: AgentKind::Rover,
        position: [(i % 16) as f64 * 3.0, (i / 16) as f64 * 3.0],
        speed: 0.5,
        energy: 1000.0,
        energy_per_meter: 1.0,
        competences: competences.iter().map(|c| c.to_string()).collect(),
        life_support: false,
    }
}

fn task(id: &str, position: [f64; 2], competences: &[&str]) -> TaskSpec {
    TaskSpec {
        id: id.into(),
        kind: "SURVEY".into(),
        position,
        competences: competences.iter().map(|c| c.to_string()).collect(),
        duration: 10.0,
        energy: 1.0,
        after: Vec::new(),
        approval: false,
        value: 1.0,
    }
}

fn team(n: usize, special: &[(usize, &str)]) -> Scenario {
    Scenario {
        name: format!("team-{n}"),
        seed: None,
        agents: (0..n)
            .map(|i| match special.iter().find(|(j, _)| *j == i) {
                Some((_, c)) => rover(i, &[c]),
                None => rover(i, &["CAMERA"]),
            })
            .collect(),
        tasks: Vec::new(),
        state: Default::default(),
    }
}

#[test]
fn agents_past_index_64_form_coalitions() {
    // Only r70 drills and only r127 carries a spectrometer: the task needs both.
    let mut s = team(128, &[(70, "DRILLING"), (127, "SPECTROMETER")]);
    s.tasks
        .push(task("core", [10.0, 10.0], &["DRILLING", "SPECTROMETER"]));
    s.tasks.push(task("drill", [4.0, 4.0], &["DRILLING"]));
    let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 20);
    assert_eq!(plan.tasks_done, 2, "unassigned: {:?}", plan.unassigned);
    let mut members = doers(&plan, "core");
    members.sort();
    assert_eq!(members, ["r127", "r70"]);
    assert_eq!(doers(&plan, "drill"), ["r70"]);
}

#[test]
fn the_nearest_of_a_hundred_agents_is_sent() {
    // A task next to r99's start: the cheapest plan sends r99, whose bit is past 64.
    let mut s = team(100, &[]);
    let near = s.agents[99].position;
    s.tasks
        .push(task("look", [near[0] + 0.5, near[1]], &["CAMERA"]));
    let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 20);
    assert_eq!(doers(&plan, "look"), ["r99"]);
}

#[test]
fn a_team_over_the_limit_is_refused_with_the_limit_named() {
    let mut s = team(basestation::planner::model::MAX_AGENTS + 1, &[]);
    s.tasks.push(task("look", [1.0, 1.0], &["CAMERA"]));
    let err = s
        .validate("team")
        .expect_err("129 agents are over the limit");
    assert!(
        err.to_string().contains("more than 128 agents"),
        "unexpected error: {err}"
    );
}

#[test]
fn a_task_needing_three_competences_from_a_team_of_99_keeps_the_time_limit() {
    // 33 holders of each competence: 35,937 minimal coalitions if all were considered.
    const NEEDS: [&str; 3] = ["DRILLING", "STORAGE", "SPECTROMETER"];
    let mut s = team(99, &[]);
    for (i, a) in s.agents.iter_mut().enumerate() {
        a.competences = vec![NEEDS[i % 3].to_string()];
    }
    s.tasks.push(task("core", [20.0, 9.0], &NEEDS));
    s.tasks.push(task("store", [5.0, 5.0], &["STORAGE"]));
    let budget = Budget {
        time_limit: Duration::from_millis(200),
        branching: Branching::Widening { max: usize::MAX },
        seed: 1,
        threads: 2,
        max_expansions: None,
    };
    let started = Instant::now();
    let plan = Planner::plan(&s, &budget, &CancelToken::new(), |_| {})
        .unwrap()
        .plan;
    let took = started.elapsed();
    // Generous against a loaded machine; without the bound it takes far longer.
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert_eq!(plan.tasks_done, 2, "unassigned: {:?}", plan.unassigned);
    let mut kinds: Vec<String> = doers(&plan, "core")
        .iter()
        .map(|id| s.agents.iter().find(|a| &a.id == id).unwrap().competences[0].clone())
        .collect();
    kinds.sort();
    assert_eq!(kinds, ["DRILLING", "SPECTROMETER", "STORAGE"]);
}

//! Property tests: every plan the planner returns for a random scenario passes the
//! validator, and respects precedence, competences, coalitions, energy, disabled
//! agents and emergencies.

use std::time::Duration;

use basestation::planner::model::Model;
use basestation::planner::scenario::{
    AgentKind, AgentSpec, HelpRequest, MissionState, Scenario, TaskSpec,
};
use basestation::planner::validate::check_plan;
use basestation::{Action, Branching, Budget, CancelToken, Planner};
use proptest::prelude::*;

const COMPETENCES: [&str; 4] = ["DRILLING", "STORAGE", "TAKING_PICTURE", "WATER_ANALYSIS"];

fn names(mask: u8) -> Vec<String> {
    (0..4)
        .filter(|b| mask & (1 << b) != 0)
        .map(|b| COMPETENCES[b].to_string())
        .collect()
}

type RawAgent = ((f64, f64), f64, f64, u8, bool);
type RawTask = ((f64, f64), u8, f64, f64, u8, u8);

fn build(agents: Vec<RawAgent>, tasks: Vec<RawTask>, state: (u16, u8, bool)) -> Scenario {
    let agents: Vec<AgentSpec> = agents
        .into_iter()
        .enumerate()
        .map(|(i, ((x, y), speed, energy, comps, life))| AgentSpec {
            id: format!("a{i}"),
            kind: if i == 0 {
                AgentKind::Astronaut
            } else {
                AgentKind::Rover
            },
            position: [x, y],
            speed,
            energy,
            energy_per_meter: 1.0,
            competences: names(comps),
            life_support: life,
        })
        .collect();
    let tasks: Vec<TaskSpec> = tasks
        .into_iter()
        .enumerate()
        .map(
            |(i, ((x, y), comps, duration, energy, deps, value))| TaskSpec {
                id: format!("t{i}"),
                kind: "SURVEY".into(),
                position: [x, y],
                // At most two competences, so most tasks are doable by someone.
                competences: names(comps & 0b1010 | comps & 0b0001),
                duration,
                energy,
                after: (0..i)
                    .filter(|j| deps & (1 << (j % 8)) != 0 && (i + j) % 3 == 0)
                    .map(|j| format!("t{j}"))
                    .collect(),
                approval: false,
                value: [1.0, 2.0, 0.5][usize::from(value % 3)],
            },
        )
        .collect();
    let (done, disabled, emergency) = state;
    let mut st = MissionState {
        done: tasks
            .iter()
            .enumerate()
            .filter(|(i, _)| done & (1 << i) != 0)
            .map(|(_, t)| t.id.clone())
            .collect(),
        disabled: agents
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(i, _)| disabled & (1 << i) != 0)
            .map(|(_, a)| a.id.clone())
            .collect(),
        help: Vec::new(),
    };
    if emergency {
        st.help.push(HelpRequest {
            astronaut: "a0".into(),
            kind: HelpRequest::EMERGENCY.into(),
        });
    }
    Scenario {
        name: "random".into(),
        seed: None,
        agents,
        tasks,
        state: st,
    }
}

/// Random small scenarios; `with_state` adds done tasks, disabled agents and
/// emergencies.
pub fn small_scenario(max_tasks: usize, with_state: bool) -> impl Strategy<Value = Scenario> {
    let point = (-20.0..20.0f64, -20.0..20.0f64);
    let agent = (
        point.clone(),
        0.5..3.0f64,
        10.0..120.0f64,
        0u8..16,
        any::<bool>(),
    );
    let task = (
        point,
        0u8..16,
        0.0..8.0f64,
        0.0..10.0f64,
        any::<u8>(),
        any::<u8>(),
    );
    let state = if with_state {
        (0u16..64, 0u8..16, any::<bool>()).boxed()
    } else {
        Just((0u16, 0u8, false)).boxed()
    };
    (
        prop::collection::vec(agent, 1..=4),
        prop::collection::vec(task, 1..=max_tasks),
        state,
    )
        .prop_map(|(a, t, s)| build(a, t, s))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn every_plan_passes_the_validator_and_respects_the_mission_state(
        s in small_scenario(12, true),
        branching in 1usize..4,
        threads in 1usize..3,
    ) {
        let budget = Budget {
            time_limit: Duration::from_millis(30),
            branching: Branching::Fixed(branching),
            seed: 3,
            threads,
            max_expansions: None,
        };
        let outcome = Planner::plan(&s, &budget, &CancelToken::new(), |_| {}).unwrap();
        let plan = outcome.plan;
        let model = Model::new(&s).unwrap();
        let score = check_plan(&model, &plan).map_err(|e| TestCaseError::fail(
            e.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"),
        ))?;
        prop_assert!((score.value - plan.value).abs() < 1e-9);
        // No disabled agent and no astronaut in an emergency acts, except as noted.
        for a in &plan.actions {
            for id in a.agents() {
                prop_assert!(!s.state.disabled.contains(id), "disabled {id} acts");
                if s.state.has_emergency() {
                    prop_assert!(id != "a0", "astronaut in need acts");
                }
            }
        }
        // Every task is done, already done, or explained.
        for t in &s.tasks {
            let planned = plan.actions.iter().any(|a| a.task() == Some(t.id.as_str()));
            let explained = plan.unassigned.iter().any(|u| u.task == t.id && !u.reason.is_empty());
            let before = s.state.done.contains(&t.id);
            prop_assert!(u8::from(planned) + u8::from(explained) + u8::from(before) == 1, "task {}", t.id);
        }
        // An emergency is served first by the earliest-arriving capable agent.
        if s.state.has_emergency() {
            let rescue = plan.actions.iter().find(|a| matches!(a, Action::Rescue { .. }));
            let capable: Vec<f64> = s.agents.iter().skip(1)
                .filter(|a| a.life_support && !s.state.disabled.contains(&a.id))
                .filter(|a| {
                    let d = (a.position[0] - s.agents[0].position[0]).hypot(a.position[1] - s.agents[0].position[1]);
                    d * a.energy_per_meter <= a.energy
                })
                .map(|a| (a.position[0] - s.agents[0].position[0]).hypot(a.position[1] - s.agents[0].position[1]) / a.speed)
                .collect();
            match rescue {
                None => prop_assert!(capable.is_empty() && !outcome.warnings.is_empty()),
                Some(r) => {
                    let best = capable.iter().copied().fold(f64::INFINITY, f64::min);
                    prop_assert!((r.end_s() - best).abs() < 1e-5, "rescue at {} but {best} possible", r.end_s());
                }
            }
        }
    }
}

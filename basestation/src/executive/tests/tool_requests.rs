//! Tool-help requests the team cannot serve: a malformed competence name, or one
//! nobody else holds. Each is answered with a refusal and never reaches the planner,
//! so later re-plans (an emergency above all) still work.

use protocol::{HelpType, Name};

use super::*;

fn tool(name: &str) -> Option<AstronautStatus> {
    let mut n = Name::new();
    n.push_str(name).expect("fits a name");
    help(Some(HelpType::Competence(n)), false)
}

/// Every planning request in `effects` is for a scenario the planner accepts.
fn assert_plannable(effects: &[Effect]) {
    if let Some(r) = plan_request(effects) {
        let checked = r.scenario.validate("re-plan");
        assert!(checked.is_ok(), "{:?}: {checked:?}", r.reason);
    }
}

fn refusal(effects: &[Effect]) -> Option<String> {
    events(effects).into_iter().find_map(|ev| match ev {
        ExecEvent::HelpRefused {
            astronaut, reason, ..
        } if astronaut == "astronaut0" => Some(reason.clone()),
        _ => None,
    })
}

/// The unit team and a second astronaut, astronaut0 walking and rover1 on a long
/// traverse (so the mission goes on).
fn two_astronauts() -> Executive {
    let mut s = scenario();
    s.agents.push(agent(
        "astronaut3",
        AgentKind::Astronaut,
        [2.0, 0.0],
        &["A"],
    ));
    let mut e = Executive::new(s, config());
    let connected = connect_all(&mut e, &["astronaut0", "rover1", "rover2", "astronaut3"]);
    apply_first_plan(
        &mut e,
        &connected,
        0.1,
        vec![
            goto("astronaut0", [0.0, 20.0], 0.0, 20.0),
            goto("rover1", [10.0, 90.0], 0.0, 90.0),
        ],
    );
    e
}

#[test]
fn a_malformed_competence_is_refused_and_later_replans_still_work() {
    for bad in ["drill", "a b", ""] {
        let mut e = two_astronauts();
        let asked = msg(&mut e, 1.0, "astronaut0", update([0.0, 1.0], tool(bad)));
        let reason = refusal(&asked).unwrap_or_else(|| panic!("{bad:?} not refused"));
        assert!(reason.contains("upper-case"), "{bad:?}: {reason}");
        assert!(plan_request(&asked).is_none(), "{bad:?} is not planned");
        assert!(
            sends(&asked)
                .iter()
                .all(|(_, m)| !matches!(m, ToAgent::Stop)),
            "the astronaut walks on"
        );
        assert!(
            asked.iter().any(|f| matches!(f, Effect::Send { agent, message: ToAgent::Schedule { .. } } if agent == "astronaut0")),
            "the astronaut is answered with its unchanged schedule"
        );
        assert_eq!(
            e.snapshot().agents[0].help_refused.as_deref(),
            Some(reason.as_str())
        );
        // The other astronaut's emergency is planned from a scenario the planner takes.
        let emergency = msg(
            &mut e,
            3.0,
            "astronaut3",
            update([2.0, 0.0], help(Some(HelpType::Emergency), false)),
        );
        let r = plan_request(&emergency).expect("the emergency is planned");
        assert_eq!(r.reason, ReplanReason::Emergency);
        assert_plannable(&emergency);
        assert_eq!(r.scenario.state.help.len(), 1, "{:?}", r.scenario.state);
    }
}

#[test]
fn a_competence_nobody_else_holds_is_refused_and_the_astronaut_carries_on() {
    let (mut e, _) = running(vec![
        goto("astronaut0", [0.0, 20.0], 0.0, 20.0),
        goto("astronaut0", [0.0, 40.0], 20.0, 40.0),
    ]);
    // "A" is the astronaut's own competence; nobody holds "LASER".
    for name in ["LASER", "A"] {
        let asked = msg(&mut e, 1.0, "astronaut0", update([0.0, 1.0], tool(name)));
        let reason = refusal(&asked).unwrap_or_else(|| panic!("{name} not refused"));
        assert!(reason.contains(name), "{reason}");
        assert!(plan_request(&asked).is_none());
        let clear = msg(
            &mut e,
            1.5,
            "astronaut0",
            update([0.0, 1.5], help(None, false)),
        );
        assert!(
            plan_request(&clear).is_none(),
            "withdrawing a refused request re-plans nothing"
        );
    }
    // It is not held waiting for a helper that never comes: its next walk goes out.
    let there = msg(
        &mut e,
        20.0,
        "astronaut0",
        ToExecutive::Arrived { x: 0.0, y: 20.0 },
    );
    assert!(
        sends(&there)
            .iter()
            .any(|(a, m)| a == "astronaut0" && matches!(m, ToAgent::Goto { y, .. } if *y == 40.0)),
        "{:?}",
        sends(&there)
    );
}

#[test]
fn a_help_request_from_a_rover_is_refused_and_later_replans_still_work() {
    for asked_for in [tool("C"), help(Some(HelpType::Emergency), false)] {
        let mut e = two_astronauts();
        let asked = msg(
            &mut e,
            1.0,
            "rover1",
            update([10.0, 1.0], asked_for.clone()),
        );
        let reason = events(&asked)
            .into_iter()
            .find_map(|ev| match ev {
                ExecEvent::HelpRefused {
                    astronaut, reason, ..
                } if astronaut == "rover1" => Some(reason.clone()),
                _ => None,
            })
            .unwrap_or_else(|| panic!("{asked_for:?} from a rover not refused"));
        assert!(reason.contains("only an astronaut"), "{reason}");
        assert!(
            plan_request(&asked).is_none(),
            "{asked_for:?} is not planned"
        );
        assert!(
            sends(&asked).is_empty(),
            "nobody is sent to the rover and it drives on: {:?}",
            sends(&asked)
        );
        let emergency = msg(
            &mut e,
            3.0,
            "astronaut3",
            update([2.0, 0.0], help(Some(HelpType::Emergency), false)),
        );
        let r = plan_request(&emergency).expect("the emergency is planned");
        assert_eq!(r.reason, ReplanReason::Emergency);
        assert_plannable(&emergency);
        assert_eq!(r.scenario.state.help.len(), 1, "{:?}", r.scenario.state);
    }
}

#[test]
fn a_tool_named_like_the_emergency_is_refused_even_when_an_agent_holds_it() {
    let mut s = scenario();
    s.agents[1].competences.push("EMERGENCY".into());
    s.agents.push(agent(
        "astronaut3",
        AgentKind::Astronaut,
        [2.0, 0.0],
        &["A"],
    ));
    let mut e = Executive::new(s, config());
    let connected = connect_all(&mut e, &["astronaut0", "rover1", "rover2", "astronaut3"]);
    apply_first_plan(
        &mut e,
        &connected,
        0.1,
        vec![goto("rover1", [10.0, 90.0], 0.0, 90.0)],
    );
    let asked = msg(
        &mut e,
        1.0,
        "astronaut0",
        update([0.0, 0.0], tool("EMERGENCY")),
    );
    let reason = refusal(&asked).expect("a tool called EMERGENCY is refused");
    assert!(reason.contains("emergency call"), "{reason}");
    assert!(plan_request(&asked).is_none());
    let emergency = msg(
        &mut e,
        3.0,
        "astronaut3",
        update([2.0, 0.0], help(Some(HelpType::Emergency), false)),
    );
    assert_plannable(&emergency);
    let r = plan_request(&emergency).expect("the emergency is planned");
    assert_eq!(r.scenario.state.help.len(), 1, "{:?}", r.scenario.state);
}

//! The executive's decisions, driven input by input without sockets or a planner.

use protocol::{AstronautStatus, HelpType, Outcome, ToAgent, ToExecutive, Update};

use super::state::TaskStatus;
use super::*;
use crate::ids::AgentId;
use crate::mission::{MonitorConfig, PlannerConfig};
use crate::planner::PlanOutcome;
use crate::planner::plan::{Action, Plan};
use crate::planner::scenario::{AgentKind, AgentSpec, Scenario, TaskSpec};

fn agent(id: &str, kind: AgentKind, at: [f64; 2], comps: &[&str]) -> AgentSpec {
    AgentSpec {
        id: id.into(),
        kind,
        position: at,
        speed: 1.0,
        energy: 100.0,
        energy_per_meter: 1.0,
        competences: comps.iter().map(|c| c.to_string()).collect(),
        life_support: true,
    }
}

fn task(id: &str, at: [f64; 2], comps: &[&str], after: &[&str], approval: bool) -> TaskSpec {
    TaskSpec {
        id: id.into(),
        kind: "TAKE_PICTURE".into(),
        position: at,
        competences: comps.iter().map(|c| c.to_string()).collect(),
        duration: 2.0,
        energy: 1.0,
        after: after.iter().map(|c| c.to_string()).collect(),
        approval,
        value: 1.0,
    }
}

fn scenario() -> Scenario {
    Scenario {
        name: "unit".into(),
        seed: None,
        agents: vec![
            agent("astronaut0", AgentKind::Astronaut, [0.0, 0.0], &["A"]),
            agent("rover1", AgentKind::Rover, [10.0, 0.0], &["B"]),
            agent("rover2", AgentKind::Rover, [30.0, 0.0], &["C"]),
        ],
        tasks: vec![
            task("t0", [10.0, 5.0], &["B"], &[], false),
            task("t1", [20.0, 5.0], &["B", "C"], &[], false),
            task("t2", [10.0, 5.0], &["B"], &["t0"], true),
        ],
        state: Default::default(),
    }
}

fn config() -> ExecConfig {
    ExecConfig {
        speedup: 1.0,
        planner: PlannerConfig::default(),
        monitor: MonitorConfig::default(),
        team_timeout_s: 30.0,
    }
}

fn plan(actions: Vec<Action>) -> PlanOutcome {
    PlanOutcome {
        plan: Plan {
            scenario: "unit".into(),
            tasks_done: actions.iter().filter(|a| a.task().is_some()).count(),
            value: 0.0,
            makespan_s: actions.iter().map(Action::end_s).fold(0.0, f64::max),
            rescue_arrival_s: None,
            elapsed_ms: 1.0,
            expansions: 1,
            partial_plans: 1,
            exhausted: true,
            unassigned: Vec::new(),
            actions,
        },
        warnings: Vec::new(),
    }
}

fn goto(who: &str, to: [f64; 2], start_s: f64, end_s: f64) -> Action {
    Action::Goto {
        agents: vec![who.into()],
        to,
        start_s,
        end_s,
    }
}

fn work(who: &[&str], t: &str, start_s: f64, end_s: f64) -> Action {
    let agents = who.iter().map(|w| w.to_string()).collect();
    if who.len() == 1 {
        Action::Execute {
            agents,
            task: t.into(),
            start_s,
            end_s,
        }
    } else {
        Action::Cooperate {
            agents,
            task: t.into(),
            start_s,
            end_s,
        }
    }
}

fn sends(effects: &[Effect]) -> Vec<(AgentId, ToAgent)> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::Send { agent, message }
                if !matches!(
                    message,
                    ToAgent::Schedule { .. } | ToAgent::Heartbeat { .. }
                ) =>
            {
                Some((agent.clone(), message.clone()))
            }
            _ => None,
        })
        .collect()
}

fn plan_request(effects: &[Effect]) -> Option<PlanRequest> {
    effects.iter().find_map(|e| match e {
        Effect::Plan(r) => Some(r.clone()),
        _ => None,
    })
}

fn msg(e: &mut Executive, now: f64, who: &str, message: ToExecutive) -> Vec<Effect> {
    e.handle(
        now,
        Input::Message {
            agent: who.into(),
            message,
            at_s: now,
        },
    )
}

fn update(at: [f64; 2], astronaut: Option<AstronautStatus>) -> ToExecutive {
    ToExecutive::Update(Update {
        x: at[0] as f32,
        y: at[1] as f32,
        heading: 0.0,
        speed: 0.0,
        energy: 90.0,
        astronaut,
    })
}

fn help(h: Option<HelpType>, disabled: bool) -> Option<AstronautStatus> {
    Some(AstronautStatus {
        disabled,
        require_help: h.is_some(),
        help: h,
    })
}

/// Connects `ids` at time 0, numbering their links in order; returns what the last
/// connection produced.
fn connect_all(e: &mut Executive, ids: &[&str]) -> Vec<Effect> {
    let mut effects = Vec::new();
    for (i, id) in ids.iter().enumerate() {
        effects = e.handle(
            0.0,
            Input::Connected {
                agent: (*id).into(),
                conn: i as u64,
                peer: "test".into(),
            },
        );
    }
    effects
}

/// Answers the initial plan request in `effects` at `t` with `actions`.
fn apply_first_plan(
    e: &mut Executive,
    effects: &[Effect],
    t: f64,
    actions: Vec<Action>,
) -> Vec<Effect> {
    let request = plan_request(effects).expect("the complete team is planned");
    assert_eq!(request.reason, ReplanReason::Initial);
    e.handle(
        t,
        Input::Planned {
            generation: request.generation,
            result: Ok(plan(actions)),
        },
    )
}

/// An executive with the whole team connected and `actions` applied as its plan.
fn running(actions: Vec<Action>) -> (Executive, Vec<Effect>) {
    let mut e = Executive::new(scenario(), config());
    let connected = connect_all(&mut e, &["astronaut0", "rover1", "rover2"]);
    let effects = apply_first_plan(&mut e, &connected, 0.1, actions);
    (e, effects)
}

#[test]
fn plans_only_once_the_whole_team_has_said_hello() {
    let mut e = Executive::new(scenario(), config());
    let a = e.handle(
        0.0,
        Input::Connected {
            agent: "rover1".into(),
            conn: 1,
            peer: "p".into(),
        },
    );
    let b = e.handle(
        0.0,
        Input::Connected {
            agent: "rover2".into(),
            conn: 2,
            peer: "p".into(),
        },
    );
    assert!(plan_request(&a).is_none() && plan_request(&b).is_none());
    let c = e.handle(
        0.0,
        Input::Connected {
            agent: "astronaut0".into(),
            conn: 3,
            peer: "p".into(),
        },
    );
    assert_eq!(
        plan_request(&c).map(|r| r.reason),
        Some(ReplanReason::Initial)
    );
}

#[test]
fn a_cooperative_task_starts_only_when_every_partner_has_arrived() {
    let (mut e, first) = running(vec![
        goto("rover1", [20.0, 5.0], 0.0, 11.2),
        goto("rover2", [20.0, 5.0], 0.0, 11.2),
        work(&["rover1", "rover2"], "t1", 11.2, 13.2),
    ]);
    assert_eq!(sends(&first).len(), 2, "both gotos go out at once");
    let after_one = msg(
        &mut e,
        5.0,
        "rover1",
        ToExecutive::Arrived { x: 20.0, y: 5.0 },
    );
    assert!(sends(&after_one).is_empty(), "rover1 waits for its partner");
    let after_both = msg(
        &mut e,
        9.0,
        "rover2",
        ToExecutive::Arrived { x: 20.0, y: 5.0 },
    );
    let sent = sends(&after_both);
    assert_eq!(sent.len(), 2);
    assert!(
        sent.iter()
            .all(|(_, m)| matches!(m, ToAgent::Execute { task: 1, .. }))
    );
}

#[test]
fn a_task_waits_for_its_prerequisite_to_be_done() {
    let (mut e, _) = running(vec![
        goto("rover2", [10.0, 5.0], 0.0, 20.6),
        goto("rover1", [10.0, 5.0], 0.0, 5.0),
        work(&["rover1"], "t0", 5.0, 25.0),
        work(&["rover2"], "t2", 25.0, 27.0),
    ]);
    msg(
        &mut e,
        1.0,
        "rover1",
        ToExecutive::Arrived { x: 10.0, y: 5.0 },
    );
    let early = msg(
        &mut e,
        2.0,
        "rover2",
        ToExecutive::Arrived { x: 10.0, y: 5.0 },
    );
    assert!(sends(&early).is_empty(), "t2 needs t0 done first");
    let done = msg(
        &mut e,
        3.0,
        "rover1",
        ToExecutive::TaskCompletion {
            task_type: protocol::name("TAKE_PICTURE").unwrap(),
            task: 0,
            outcome: Outcome::Success,
        },
    );
    assert!(
        sends(&done)
            .iter()
            .any(|(a, m)| a == "rover2" && matches!(m, ToAgent::Execute { task: 2, .. }))
    );
}

#[test]
fn an_emergency_sends_the_nearest_life_support_agent_before_the_short_replan() {
    let (mut e, _) = running(vec![
        goto("rover1", [10.0, 5.0], 0.0, 5.0),
        goto("rover2", [20.0, 5.0], 0.0, 10.0),
    ]);
    msg(&mut e, 1.0, "rover1", update([10.0, 1.0], None));
    msg(&mut e, 1.0, "rover2", update([29.0, 0.0], None));
    let effects = msg(
        &mut e,
        1.2,
        "astronaut0",
        update([1.0, 0.0], help(Some(HelpType::Emergency), false)),
    );
    let sent = sends(&effects);
    assert!(
        sent.iter().any(|(a, m)| a == "rover1"
            && matches!(m, ToAgent::Goto { x, .. } if (*x - 1.0).abs() < 1e-3))
    );
    let request = plan_request(&effects).expect("an emergency re-plan");
    assert_eq!(request.reason, ReplanReason::Emergency);
    assert_eq!(
        request.budget.time_limit,
        std::time::Duration::from_millis(500)
    );
    assert!(request.scenario.state.has_emergency());
}

#[test]
fn a_silent_agent_is_lost_and_planned_without() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 5.0], 0.0, 5.0)]);
    msg(&mut e, 1.5, "rover1", update([10.0, 1.0], None));
    msg(&mut e, 1.5, "astronaut0", update([0.0, 0.0], None));
    let effects = e.handle(3.0, Input::Tick);
    let request = plan_request(&effects).expect("a re-plan");
    assert_eq!(request.reason, ReplanReason::AgentLost);
    assert_eq!(request.scenario.state.disabled, vec!["rover2".to_string()]);
}

#[test]
fn a_reconnected_agent_gets_its_current_command_afresh() {
    let (mut e, _) = running(vec![
        goto("rover1", [10.0, 5.0], 0.0, 5.0),
        work(&["rover1"], "t0", 5.0, 7.0),
    ]);
    e.handle(
        1.0,
        Input::Disconnected {
            agent: "rover1".into(),
            conn: 1,
            reason: "reset".into(),
        },
    );
    let back = e.handle(
        1.5,
        Input::Connected {
            agent: "rover1".into(),
            conn: 9,
            peer: "p".into(),
        },
    );
    let sent = sends(&back);
    assert_eq!(sent.len(), 1, "only the step under way: {sent:?}");
    assert!(matches!(sent[0].1, ToAgent::Goto { x, y } if x == 10.0 && y == 5.0));
    // A stale close of the old link must not detach the new one.
    e.handle(
        1.6,
        Input::Disconnected {
            agent: "rover1".into(),
            conn: 1,
            reason: "late".into(),
        },
    );
    let arrived = msg(
        &mut e,
        2.0,
        "rover1",
        ToExecutive::Arrived { x: 10.0, y: 5.0 },
    );
    assert!(
        sends(&arrived)
            .iter()
            .any(|(_, m)| matches!(m, ToAgent::Execute { task: 0, .. }))
    );
}

#[test]
fn a_refused_approval_fails_the_task_and_replans_it() {
    let (mut e, asked) = awaiting_approval(&[]);
    assert!(
        sends(&asked).iter().any(
            |(a, m)| a == "astronaut0" && matches!(m, ToAgent::ApprovalRequest { task: 2, .. })
        )
    );
    let answered = msg(
        &mut e,
        3.0,
        "astronaut0",
        ToExecutive::Answer {
            task: 2,
            yes: false,
        },
    );
    let request = plan_request(&answered).expect("a re-plan");
    assert_eq!(request.reason, ReplanReason::TaskFailed);
    assert!(!request.scenario.state.done.contains(&"t2".to_string()));
    assert!(
        request.scenario.tasks.iter().any(|t| t.id == "t2"),
        "the task is planned again"
    );
}

#[test]
fn a_task_that_keeps_failing_is_given_up_with_what_needs_it() {
    let (mut e, _) = running(vec![work(&["rover1"], "t0", 0.0, 2.0)]);
    let fail = || ToExecutive::TaskCompletion {
        task_type: protocol::name("TAKE_PICTURE").unwrap(),
        task: 0,
        outcome: Outcome::Failure(heapless::String::new()),
    };
    let first = msg(&mut e, 1.0, "rover1", fail());
    let r1 = plan_request(&first).expect("re-plan after the first failure");
    assert_eq!(
        r1.scenario.agents[1].competences,
        vec!["B".to_string()],
        "competences are kept"
    );
    e.handle(
        1.1,
        Input::Planned {
            generation: r1.generation,
            result: Ok(plan(vec![work(&["rover1"], "t0", 0.0, 2.0)])),
        },
    );
    let second = msg(&mut e, 2.0, "rover1", fail());
    let r2 = plan_request(&second).expect("re-plan after the second failure");
    let ids: Vec<&str> = r2.scenario.tasks.iter().map(|t| t.id.as_str()).collect();
    assert_eq!(ids, vec!["t1"], "t0 and t2 (which needs t0) are left out");
    assert_eq!(e.summary().abandoned, vec!["t0".to_string()]);
}

#[test]
fn a_tool_request_is_planned_and_its_cancellation_replans_again() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 5.0], 0.0, 5.0)]);
    let asked = msg(
        &mut e,
        1.0,
        "astronaut0",
        update(
            [0.0, 0.0],
            help(
                Some(HelpType::Competence(protocol::name("C").unwrap())),
                false,
            ),
        ),
    );
    let r = plan_request(&asked).expect("tool help is planned");
    assert_eq!(r.reason, ReplanReason::ToolHelp);
    assert_eq!(r.scenario.state.help[0].kind, "C");
    e.handle(
        1.1,
        Input::Planned {
            generation: r.generation,
            result: Ok(plan(vec![
                goto("rover1", [10.0, 5.0], 0.0, 5.0),
                goto("rover2", [0.0, 0.0], 0.0, 30.0),
            ])),
        },
    );
    let cancelled = msg(
        &mut e,
        2.0,
        "astronaut0",
        update([0.0, 0.0], help(None, false)),
    );
    let r = plan_request(&cancelled).expect("cancellation re-plans");
    assert_eq!(r.reason, ReplanReason::HelpCancelled);
    assert!(r.scenario.state.help.is_empty());
}

#[test]
fn an_astronaut_leaving_is_planned_without_and_the_mission_then_ends() {
    let (mut e, _) = running(vec![goto("astronaut0", [5.0, 0.0], 0.0, 5.0)]);
    let left = msg(
        &mut e,
        1.0,
        "astronaut0",
        update([1.0, 0.0], help(None, true)),
    );
    let r = plan_request(&left).expect("a re-plan");
    assert_eq!(r.reason, ReplanReason::AstronautLeft);
    assert!(
        r.scenario
            .state
            .disabled
            .contains(&"astronaut0".to_string())
    );
    let end = e.handle(
        1.2,
        Input::Planned {
            generation: r.generation,
            result: Ok(plan(vec![])),
        },
    );
    assert!(end.iter().any(|x| matches!(x, Effect::Finished(_))));
    assert!(e.is_finished());
}

/// rover1 does t0 then the approval task t2, sending `image` (if any) with its result.
fn awaiting_approval(image: &[u8]) -> (Executive, Vec<Effect>) {
    let (mut e, _) = running(vec![
        work(&["rover1"], "t0", 0.0, 2.0),
        work(&["rover1"], "t2", 2.0, 4.0),
    ]);
    let ok = |t| ToExecutive::TaskCompletion {
        task_type: protocol::name("TAKE_PICTURE").unwrap(),
        task: t,
        outcome: Outcome::Success,
    };
    msg(&mut e, 1.0, "rover1", ok(0));
    if !image.is_empty() {
        for chunk in protocol::image::split(7, image).unwrap() {
            msg(&mut e, 1.5, "rover1", ToExecutive::Image(chunk));
        }
    }
    let asked = msg(&mut e, 2.0, "rover1", ok(2));
    (e, asked)
}

#[test]
fn the_rovers_image_reaches_the_astronauts_interface_with_the_request() {
    let image: Vec<u8> = (0..700u32).map(|i| (i * 7) as u8).collect();
    let (mut e, asked) = awaiting_approval(&image);
    assert!(
        sends(&asked).iter().any(|(a, m)| a == "astronaut0"
            && matches!(m, ToAgent::ApprovalRequest { task: 2, image: 7 }))
    );
    let snap = e.snapshot();
    assert_eq!(snap.approvals.len(), 1);
    let pending = &snap.approvals[0];
    assert_eq!(
        (pending.task.as_str(), pending.astronaut.as_str()),
        ("t2", "astronaut0")
    );
    assert_eq!(
        pending.image_from.as_ref().map(AgentId::as_str),
        Some("rover1")
    );
    assert_eq!(pending.image_len, image.len());
    assert_eq!(pending.image_bytes.as_deref(), Some(image.as_slice()));
    msg(
        &mut e,
        3.0,
        "astronaut0",
        ToExecutive::Answer { task: 2, yes: true },
    );
    let snap = e.snapshot();
    assert!(snap.approvals.is_empty());
    assert_eq!(snap.tasks[2].status, TaskStatus::Done);
}

#[test]
fn an_approval_whose_astronaut_is_lost_is_accepted_rather_than_left_waiting() {
    let (mut e, _) = awaiting_approval(&[1, 2, 3]);
    // The rovers keep talking; the astronaut falls silent past the agent timeout.
    let timeout = MonitorConfig::default().agent_timeout_s;
    let later = 2.0 + timeout + 1.0;
    msg(&mut e, later - 0.5, "rover1", update([10.0, 5.0], None));
    msg(&mut e, later - 0.5, "rover2", update([30.0, 0.0], None));
    let effects = e.handle(later, Input::Tick);
    let events: Vec<&ExecEvent> = effects
        .iter()
        .filter_map(|f| match f {
            Effect::Event(t) => Some(&t.event),
            _ => None,
        })
        .collect();
    assert!(
        events.iter().any(|ev| matches!(ev, ExecEvent::ApprovalWithdrawn { task, reason, .. } if task == "t2" && reason == "lost"))
    );
    assert!(
        events
            .iter()
            .any(|ev| matches!(ev, ExecEvent::ApprovalSkipped { task } if task == "t2"))
    );
    assert_eq!(e.snapshot().tasks[2].status, TaskStatus::Done);
    assert!(e.snapshot().approvals.is_empty());
}

#[test]
fn an_astronaut_back_on_a_new_link_is_asked_again() {
    let (mut e, _) = awaiting_approval(&[9; 10]);
    msg(&mut e, 2.4, "astronaut0", update([0.0, 0.0], None));
    e.handle(
        2.5,
        Input::Disconnected {
            agent: "astronaut0".into(),
            conn: 0,
            reason: "radio".into(),
        },
    );
    let tick = e.handle(2.6, Input::Tick);
    assert!(sends(&tick).is_empty(), "a disconnected astronaut keeps it");
    let back = e.handle(
        3.0,
        Input::Connected {
            agent: "astronaut0".into(),
            conn: 5,
            peer: "p".into(),
        },
    );
    assert!(
        sends(&back).iter().any(|(a, m)| a == "astronaut0"
            && matches!(m, ToAgent::ApprovalRequest { task: 2, image: 7 }))
    );
}

fn events(effects: &[Effect]) -> Vec<&ExecEvent> {
    effects
        .iter()
        .filter_map(|f| match f {
            Effect::Event(t) => Some(&t.event),
            _ => None,
        })
        .collect()
}

#[test]
fn a_rover_heard_again_after_its_link_timeout_gets_its_goto_again() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    let steady = msg(&mut e, 0.5, "rover1", update([10.0, 1.0], None));
    assert!(sends(&steady).is_empty(), "updates in time change nothing");
    // 1.2 s of silence: past the rover's 1 s link timeout, short of agent_timeout.
    let back = msg(&mut e, 1.7, "rover1", update([10.0, 2.0], None));
    let sent = sends(&back);
    assert!(
        sent.iter().any(|(a, m)| a == "rover1"
            && matches!(m, ToAgent::Goto { x, y } if *x == 10.0 && *y == 50.0)),
        "{sent:?}"
    );
    assert!(
        events(&back)
            .iter()
            .any(|ev| matches!(ev, ExecEvent::Resent { agent, .. } if agent == "rover1"))
    );
}

#[test]
fn a_hello_on_a_live_link_resends_the_step_under_way() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    let hello = ToExecutive::Hello(protocol::Hello {
        name: protocol::name("rover1").unwrap(),
        kind: protocol::AgentKind::Rover,
        competences: heapless::Vec::new(),
        protocol_version: protocol::PROTOCOL_VERSION,
        nonce: None,
    });
    let sent = sends(&msg(&mut e, 0.5, "rover1", hello));
    assert_eq!(sent.len(), 1, "{sent:?}");
    assert!(matches!(sent[0], (ref a, ToAgent::Goto { .. }) if a == "rover1"));
}

#[test]
fn an_update_with_a_non_finite_value_is_dropped_and_the_last_position_kept() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    msg(&mut e, 0.5, "rover1", update([10.0, 3.0], None));
    let bad = msg(&mut e, 0.6, "rover1", update([f64::NAN, 3.0], None));
    assert!(
        events(&bad)
            .iter()
            .any(|ev| matches!(ev, ExecEvent::MessageDropped { agent, .. } if agent == "rover1"))
    );
    let snap = e.snapshot();
    assert_eq!(snap.agents[1].position, [10.0, 3.0]);
}

#[test]
fn an_update_off_the_map_is_dropped_so_a_replan_never_starts_there() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    msg(&mut e, 0.5, "rover1", update([10.0, 3.0], None));
    let far = msg(&mut e, 0.6, "rover1", update([2.0e5, 3.0], None));
    assert!(events(&far).iter().any(
        |ev| matches!(ev, ExecEvent::MessageDropped { reason, .. } if reason.contains("100 km"))
    ));
    let lost = e.handle(3.0, Input::Tick);
    let r = plan_request(&lost).expect("a re-plan");
    assert!(r.scenario.validate("re-plan").is_ok());
    assert_eq!(r.scenario.agents[1].position, [10.0, 3.0]);
}

#[test]
fn the_rescuer_is_the_nearest_agent_that_can_hear_the_goto() {
    let (mut e, _) = running(vec![]);
    msg(&mut e, 0.5, "rover1", update([1.0, 0.0], None));
    msg(&mut e, 0.5, "rover2", update([29.0, 0.0], None));
    e.handle(
        0.6,
        Input::Disconnected {
            agent: "rover1".into(),
            conn: 1,
            reason: "radio".into(),
        },
    );
    let effects = msg(
        &mut e,
        0.7,
        "astronaut0",
        update([0.0, 0.0], help(Some(HelpType::Emergency), false)),
    );
    let gotos: Vec<_> = sends(&effects)
        .into_iter()
        .filter(|(_, m)| matches!(m, ToAgent::Goto { .. }))
        .collect();
    assert_eq!(gotos.len(), 1, "{gotos:?}");
    assert_eq!(
        gotos[0].0, "rover2",
        "rover1 is nearer but its link is down"
    );
}

#[test]
fn a_kept_goto_is_judged_late_from_the_replan_not_from_its_first_dispatch() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    let t = 20.0;
    msg(&mut e, t, "rover1", update([10.0, 20.0], None));
    msg(&mut e, t, "astronaut0", update([0.0, 0.0], None));
    msg(&mut e, t, "rover2", update([30.0, 0.0], None));
    // An astronaut's tool request re-plans; the new plan keeps rover1's traverse.
    replan_after_tool_request(&mut e, t, vec![goto("rover1", [10.0, 50.0], 0.0, 30.0)]);
    let snap = e.snapshot();
    let (step, started) = snap.agents[1].current.clone().expect("still travelling");
    assert!(matches!(step.kind, super::state::StepKind::Goto { .. }));
    assert!(
        (started - t).abs() < 1e-6,
        "started {started}, re-planned at {t}"
    );
    assert!((step.planned_end_s - (t + 30.0)).abs() < 1e-6);
}

#[test]
fn an_agent_connecting_during_the_first_planning_is_planned_in_afterwards() {
    let mut e = Executive::new(scenario(), config());
    connect_all(&mut e, &["astronaut0", "rover1"]);
    // The team timeout passes: planning starts without rover2.
    let started = e.handle(31.0, Input::Tick);
    let first = plan_request(&started).expect("planned without the missing agent");
    assert_eq!(first.scenario.state.disabled, vec!["rover2".to_string()]);
    e.handle(
        31.1,
        Input::Connected {
            agent: "rover2".into(),
            conn: 2,
            peer: "p".into(),
        },
    );
    let applied = e.handle(
        32.0,
        Input::Planned {
            generation: first.generation,
            result: Ok(plan(vec![work(&["rover1"], "t0", 0.0, 2.0)])),
        },
    );
    let next = plan_request(&applied).expect("a re-plan for the latecomer");
    assert_eq!(next.reason, ReplanReason::AgentBack);
    assert!(next.scenario.state.disabled.is_empty());
}

#[test]
fn the_first_plan_is_timed_from_when_it_is_applied() {
    let mut e = Executive::new(scenario(), config());
    let connected = connect_all(&mut e, &["astronaut0", "rover1", "rover2"]);
    // The search takes its whole 2 s budget.
    apply_first_plan(
        &mut e,
        &connected,
        2.0,
        vec![work(&["rover1"], "t0", 0.0, 2.0)],
    );
    assert_eq!(e.snapshot().tasks[0].planned_end_s, Some(4.0));
}

#[test]
fn a_second_emergency_does_not_take_the_first_ones_rescuer() {
    let mut s = scenario();
    s.agents.push(agent(
        "astronaut3",
        AgentKind::Astronaut,
        [2.0, 0.0],
        &["A"],
    ));
    let mut e = Executive::new(s, config());
    let connected = connect_all(&mut e, &["astronaut0", "rover1", "rover2", "astronaut3"]);
    apply_first_plan(&mut e, &connected, 0.1, vec![]);
    msg(&mut e, 0.5, "rover1", update([1.0, 0.0], None));
    msg(&mut e, 0.5, "rover2", update([29.0, 0.0], None));
    let rescuer_of = |effects: &[Effect]| {
        sends(effects)
            .into_iter()
            .find(|(_, m)| matches!(m, ToAgent::Goto { .. }))
            .map(|(a, _)| a)
    };
    let first = msg(
        &mut e,
        0.6,
        "astronaut0",
        update([0.0, 0.0], help(Some(HelpType::Emergency), false)),
    );
    assert_eq!(
        rescuer_of(&first).as_ref().map(AgentId::as_str),
        Some("rover1")
    );
    // rover1 is also nearest to astronaut3, but it is on its way to astronaut0.
    let second = msg(
        &mut e,
        0.7,
        "astronaut3",
        update([2.0, 0.0], help(Some(HelpType::Emergency), false)),
    );
    assert_eq!(
        rescuer_of(&second).as_ref().map(AgentId::as_str),
        Some("rover2")
    );
    assert!(
        !sends(&second)
            .iter()
            .any(|(a, m)| a == "rover1" && matches!(m, ToAgent::Stop)),
        "rover1 keeps its rescue"
    );
}

#[test]
fn planned_energy_after_a_replan_counts_from_where_the_replan_found_the_agent() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    msg(&mut e, 5.0, "rover1", update([10.0, 20.0], None));
    msg(&mut e, 5.0, "rover2", update([30.0, 0.0], None));
    replan_after_tool_request(&mut e, 5.0, vec![goto("rover1", [10.0, 30.0], 0.0, 10.0)]);
    // Reported 90 at (10, 20); 10 m more at 1 per metre leaves 80.
    let end = e.snapshot().agents[1].energy_planned_end;
    assert!(end.is_some_and(|v| (v - 80.0).abs() < 1e-9), "{end:?}");
}

#[test]
fn an_arrival_report_for_a_goto_taken_back_does_not_end_the_new_one() {
    let (mut e, _) = running(vec![goto("rover1", [10.0, 50.0], 0.0, 50.0)]);
    msg(&mut e, 5.0, "rover1", update([10.0, 45.0], None));
    msg(&mut e, 5.0, "rover2", update([30.0, 0.0], None));
    let replanned =
        replan_after_tool_request(&mut e, 5.0, vec![goto("rover1", [40.0, 0.0], 0.0, 60.0)]);
    assert!(
        sends(&replanned)
            .iter()
            .any(|(a, m)| a == "rover1" && matches!(m, ToAgent::Goto { x, .. } if *x == 40.0))
    );
    // rover1 reached the old goal before it heard of the new one.
    let stale = msg(
        &mut e,
        5.2,
        "rover1",
        ToExecutive::Arrived { x: 10.0, y: 50.0 },
    );
    assert!(
        !events(&stale)
            .iter()
            .any(|ev| matches!(ev, ExecEvent::Arrived { .. })),
        "the stale report ends nothing"
    );
    assert!(e.snapshot().agents[1].current.is_some());
    let real = msg(
        &mut e,
        30.0,
        "rover1",
        ToExecutive::Arrived { x: 40.0, y: 0.0 },
    );
    assert!(
        events(&real)
            .iter()
            .any(|ev| matches!(ev, ExecEvent::Arrived { agent, .. } if agent == "rover1"))
    );
}

#[test]
fn a_small_delay_moves_the_partners_schedule_instead_of_replanning() {
    let (mut e, _) = running(vec![
        goto("rover1", [10.0, 50.0], 0.0, 50.0),
        goto("rover2", [10.0, 50.0], 0.0, 40.0),
        work(&["rover1", "rover2"], "t1", 50.0, 52.0),
    ]);
    let start_of_t1 = |s: &Snapshot, agent: usize| {
        s.agents[agent]
            .queue
            .iter()
            .find(|st| matches!(st.kind, super::state::StepKind::Task { task: 1, .. }))
            .map(|st| st.planned_start_s)
            .expect("t1 is queued")
    };
    let before = e.snapshot();
    let planned = start_of_t1(&before, 1);
    assert_eq!(start_of_t1(&before, 2), planned);
    // rover1 covers 0.8 m/s where 1 m/s was planned (about 12 s late over 50 m);
    // rover2 1 m/s where 1.25 m/s was planned (about 10 s late).
    let mut schedules_to_rover2 = 0;
    for k in 1..=40 {
        let t = 0.1 + f64::from(k) * 0.1;
        msg(&mut e, t, "rover1", update([10.0, 0.8 * (t - 0.1)], None));
        msg(&mut e, t, "rover2", update([10.0, t - 0.1], None));
        msg(&mut e, t, "astronaut0", update([0.0, 0.0], None));
        let tick = e.handle(t, Input::Tick);
        assert!(
            plan_request(&tick).is_none(),
            "no re-plan for a small delay"
        );
        schedules_to_rover2 += tick
            .iter()
            .filter(|f| matches!(f, Effect::Send { agent, message: ToAgent::Schedule { .. } } if agent == "rover2"))
            .count();
    }
    let after = e.snapshot();
    let (d1, d2) = (after.agents[1].delay_s, after.agents[2].delay_s);
    assert!(
        (5.0..20.0).contains(&d1) && (5.0..20.0).contains(&d2) && d1 > d2,
        "{d1} {d2}"
    );
    // The shared task waits for the later of the two, not for the sum of the delays.
    assert!((start_of_t1(&after, 1) - planned - d1).abs() < 1e-6);
    assert!((start_of_t1(&after, 2) - planned - d1).abs() < 1e-6);
    assert!(
        schedules_to_rover2 > 0,
        "the partner is sent its moved schedule"
    );
}

/// At `t`, the astronaut asks for a tool; the re-plan that follows gives `actions`.
/// Returns what applying it produced.
fn replan_after_tool_request(e: &mut Executive, t: f64, actions: Vec<Action>) -> Vec<Effect> {
    let tool = Some(HelpType::Competence(protocol::name("C").unwrap()));
    let asked = msg(e, t, "astronaut0", update([0.0, 0.0], help(tool, false)));
    let request = plan_request(&asked).expect("a re-plan");
    e.handle(
        t + 0.1,
        Input::Planned {
            generation: request.generation,
            result: Ok(plan(actions)),
        },
    )
}

mod panel_inputs;
mod stalled;
mod tool_requests;

#[test]
fn a_task_never_reported_done_fails_once_overdue_and_is_planned_again() {
    // rover1 starts t0 (2 s planned) and then says nothing of it, as an agent that
    // restarted and forgot its step would: the mission must not wait on it for ever.
    let (mut e, started) = running(vec![work(&["rover1"], "t0", 0.0, 2.0)]);
    assert!(
        sends(&started)
            .iter()
            .any(|(a, m)| a == "rover1" && matches!(m, ToAgent::Execute { task: 0, .. })),
        "t0 is under way: {started:?}"
    );
    let threshold = config().monitor.late_replan_s;
    let mut failed_at = None;
    let mut t = 0.1;
    while t < 2.0 * 2.0 + threshold + 10.0 && failed_at.is_none() {
        t += 0.5;
        // The others keep reporting, so none is lost and planned without.
        let mut effects = msg(&mut e, t, "rover1", update([10.0, 5.0], None));
        effects.extend(msg(&mut e, t, "astronaut0", update([0.0, 0.0], None)));
        effects.extend(msg(&mut e, t, "rover2", update([30.0, 0.0], None)));
        effects.extend(e.handle(t, Input::Tick));
        for ev in events(&effects) {
            if let ExecEvent::TaskFailed { task, reason, .. } = ev {
                assert_eq!(task, "t0");
                assert!(reason.contains("no report"), "{reason}");
                failed_at = Some(t);
            }
        }
        if failed_at.is_some() {
            assert!(
                sends(&effects)
                    .iter()
                    .any(|(a, m)| a == "rover1" && *m == ToAgent::Stop),
                "rover1 is told to stop"
            );
            let request = plan_request(&effects)
                .unwrap_or_else(|| panic!("a re-plan: {:?}", events(&effects)));
            assert_eq!(request.reason, ReplanReason::TaskFailed);
            assert!(request.scenario.tasks.iter().any(|t| t.id == "t0"));
        }
    }
    let at = failed_at.expect("the task never reported is failed");
    // Started at 0.1 s: overdue after twice its 2 s and the re-plan threshold.
    assert!(
        at > 0.1 + 4.0 + threshold && at <= 0.1 + 4.0 + threshold + 1.0,
        "failed at {at} s"
    );
}

//! A tool-help request over loopback TCP (thesis 4.2.4): an astronaut asks mid-mission
//! for a competence, an agent holding it is sent and arrives, and the plan goes on.

use basestation::executive::{ExecEvent, ReplanReason};
use basestation::mission::SimEventKind;

use super::executive_harness::{
    distance, done_tasks, goto_target, having, mission, replanned_for, run, script, standing_at,
};

/// The competence asked for; the astronaut does not have it.
const TOOL: &str = "DRILLING";

#[test]
fn a_tool_help_request_brings_an_agent_with_that_competence_and_the_mission_goes_on() {
    let mut m = mission("thesis-base", 20.0);
    // Only rover2 keeps the drill. It has drilled its one task by the time the
    // astronaut, working on its last task about 20 m from there, asks for it.
    only_rover2_drills(&mut m);
    script(
        &mut m,
        "astronaut0",
        28.5,
        SimEventKind::ToolHelp(TOOL.into()),
    );
    let holders: Vec<String> = m
        .scenario
        .agents
        .iter()
        .filter(|a| a.competences.iter().any(|c| c == TOOL))
        .map(|a| a.id.clone())
        .collect();
    assert_eq!(holders, ["rover2"], "one rover has {TOOL}");

    let (summary, events) = run(&m, None);

    let asked = having(
        &events,
        |e| matches!(e, ExecEvent::HelpRequested { astronaut, help } if astronaut == "astronaut0" && help == TOOL),
    );
    let asked_at = asked
        .first()
        .map(|e| e.t_s)
        .unwrap_or_else(|| panic!("no tool-help request in {events:#?}"));
    assert!(
        replanned_for(&events, &ReplanReason::ToolHelp),
        "the request is planned in: {events:#?}"
    );
    assert!(
        !replanned_for(&events, &ReplanReason::Emergency),
        "a tool request is not an emergency"
    );
    // The premise of the scripted 28.5 s: rover2's drilling is behind it, and the
    // astronaut stands at a task it is working on. A timing shift that breaks
    // either would test something else.
    let done = done_tasks(&events);
    let drilling: Vec<&str> = m
        .scenario
        .tasks
        .iter()
        .filter(|t| t.competences.iter().any(|c| c == TOOL))
        .map(|t| t.id.as_str())
        .collect();
    assert!(!drilling.is_empty(), "the scenario has {TOOL} tasks");
    for task in &drilling {
        assert!(
            done.iter().any(|(at, d)| d == task && *at < asked_at),
            "{task} ({TOOL}) is not done before the request at {asked_at} s: {events:#?}"
        );
    }
    assert!(
        standing_at(&events, "astronaut0", asked_at).is_some(),
        "the astronaut walks when it asks at {asked_at} s: {events:#?}"
    );
    let working_on = events
        .iter()
        .filter(|e| e.t_s <= asked_at)
        .rev()
        .find_map(|e| match &e.event {
            ExecEvent::TaskStarted { task, agents } if agents.iter().any(|a| a == "astronaut0") => {
                Some(task.as_str())
            }
            _ => None,
        });
    assert!(
        working_on.is_some_and(|t| !done.iter().any(|(at, d)| *d == t && *at <= asked_at)),
        "the astronaut is on no task when it asks ({working_on:?}): {events:#?}"
    );

    let arrived = having(
        &events,
        |e| matches!(e, ExecEvent::HelpArrived { target, .. } if target == "astronaut0"),
    );
    let Some((helper, arrived_at)) = arrived.first().and_then(|e| match &e.event {
        ExecEvent::HelpArrived { agent, .. } => Some((agent.to_string(), e.t_s)),
        _ => None,
    }) else {
        panic!("no helper reached the astronaut: {events:#?}")
    };
    assert!(
        holders.contains(&helper),
        "the helper {helper} holds {TOOL} (holders: {holders:?})"
    );
    assert!(arrived_at >= asked_at);

    // The astronaut is at its last goto when it asks (it works there on a task).
    let astronaut_at = events
        .iter()
        .rev()
        .filter(|e| e.t_s <= asked_at)
        .find_map(|e| match &e.event {
            ExecEvent::Dispatched { agent, command, .. } if agent == "astronaut0" => {
                goto_target(command)
            }
            _ => None,
        })
        .unwrap_or_else(|| panic!("the astronaut never moved: {events:#?}"));
    let sent_to: Vec<[f64; 2]> = events
        .iter()
        .filter(|e| e.t_s >= asked_at && e.t_s <= arrived_at)
        .filter_map(|e| match &e.event {
            ExecEvent::Dispatched { agent, command, .. } if *agent == helper => {
                goto_target(command)
            }
            _ => None,
        })
        .collect();
    assert!(
        sent_to.iter().any(|p| distance(*p, astronaut_at) < 2.0),
        "{helper} is sent a goto to the astronaut at {astronaut_at:?}, not only {sent_to:?}: {events:#?}"
    );

    let done_after = having(&events, |e| matches!(e, ExecEvent::TaskDone { .. }))
        .iter()
        .filter(|e| e.t_s > asked_at)
        .count();
    assert!(
        done_after > 0,
        "the request came while work remained: {events:#?}"
    );
    assert_eq!(
        summary.tasks_done, summary.tasks_total,
        "the whole plan is done: {events:#?}"
    );
    assert!(summary.abandoned.is_empty());
    assert!(
        events
            .iter()
            .any(|e| matches!(e.event, ExecEvent::MissionComplete { .. })),
        "the mission ends"
    );
}

#[test]
fn an_astronaut_asking_for_a_tool_while_walking_waits_for_the_helper_where_it_stopped() {
    let mut m = mission("thesis-base", 20.0);
    only_rover2_drills(&mut m);
    // At 18 s the astronaut is walking to its next task.
    script(
        &mut m,
        "astronaut0",
        18.0,
        SimEventKind::ToolHelp(TOOL.into()),
    );
    let (summary, events) = run(&m, None);
    let asked_at = having(
        &events,
        |e| matches!(e, ExecEvent::HelpRequested { astronaut, .. } if astronaut == "astronaut0"),
    )
    .first()
    .map(|e| e.t_s)
    .unwrap_or_else(|| panic!("no tool-help request in {events:#?}"));
    // The premise: the request comes on a walk, not where a goto ended.
    assert!(
        standing_at(&events, "astronaut0", asked_at).is_none(),
        "the astronaut stands still when it asks at {asked_at} s: {events:#?}"
    );
    let arrived_at = having(
        &events,
        |e| matches!(e, ExecEvent::HelpArrived { agent, target, .. } if agent == "rover2" && target == "astronaut0"),
    )
    .first()
    .map(|e| e.t_s)
    .unwrap_or_else(|| panic!("rover2 never reached the astronaut: {events:#?}"));
    let moved_meanwhile = events.iter().any(|e| {
        e.t_s > asked_at
            && e.t_s < arrived_at
            && matches!(&e.event, ExecEvent::Dispatched { agent, .. } if agent == "astronaut0")
    });
    assert!(
        !moved_meanwhile,
        "the astronaut waits for the helper: {events:#?}"
    );
    assert_eq!(
        summary.tasks_done, summary.tasks_total,
        "the whole plan is done: {events:#?}"
    );
}

/// Takes the drill from rover3, so rover2 is the one agent that can bring it.
fn only_rover2_drills(m: &mut basestation::mission::Mission) {
    for a in m.scenario.agents.iter_mut().filter(|a| a.id == "rover3") {
        a.competences.retain(|c| c != TOOL);
    }
}

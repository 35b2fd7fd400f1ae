//! Whole missions over loopback TCP with simulated agents: the plan completes, and the
//! thesis's contingencies (4.2.4) on the 24-task case are handled.

use basestation::executive::{ExecEvent, ReplanReason};
use basestation::mission::SimEventKind;

use super::executive_harness::{
    distance, done_tasks, goto_target, having, log_path, mission, replanned_for, run, script,
    standing_at, started_by, tasks_of,
};

#[test]
fn a_full_mission_over_tcp_completes_its_plan_and_logs_planned_and_actual_times() {
    let m = mission("thesis-base", 20.0);
    let log = std::env::temp_dir().join(format!("executive-full-{}.mcap", std::process::id()));
    let (summary, events) = run(&m, Some(&log));
    let planned = having(&events, |e| {
        matches!(
            e,
            ExecEvent::PlanApplied {
                reason: ReplanReason::Initial,
                ..
            }
        )
    });
    let Some(ExecEvent::PlanApplied { tasks, .. }) = planned.first().map(|e| &e.event) else {
        panic!("no initial plan in {events:#?}")
    };
    assert_eq!(summary.tasks_done, *tasks, "every planned task is done");
    assert!(summary.actual_makespan_s > 0.0 && summary.planned_makespan_s > 0.0);

    let read = basestation::mission_log::summarize_file(&log).expect("the log reads back");
    assert!(!read.truncated);
    let done: Vec<_> = read
        .events
        .iter()
        .filter(|(_, e)| e["kind"] == "task_done")
        .collect();
    assert_eq!(done.len(), summary.tasks_done, "every task end is logged");
    for (t, e) in &done {
        assert!(e["planned_end_s"].as_f64().is_some(), "planned end of {e}");
        assert!(*t > 0.0, "actual end time of {e}");
    }
    assert_eq!(
        read.end.as_ref().map(|e| e["tasks_done"].as_u64()),
        Some(Some(summary.tasks_done as u64))
    );
    assert!(
        read.per_topic.get("/link/in/rover1").copied().unwrap_or(0) > 10,
        "updates are logged"
    );
    assert!(
        read.per_topic.get("/link/out/rover1").copied().unwrap_or(0) > 0,
        "commands are logged"
    );
    let _ = std::fs::remove_file(&log);
}

#[test]
fn an_emergency_mid_mission_sends_the_nearest_life_support_agent_and_replans_the_rest() {
    let mut m = mission("thesis-24", 25.0);
    script(&mut m, "astronaut0", 30.0, SimEventKind::Emergency);
    let (summary, events) = run(&m, None);
    let sent = having(&events, |e| matches!(e, ExecEvent::HelperSent { .. }));
    let Some(ExecEvent::HelperSent {
        agent,
        target,
        latency_ms,
    }) = sent.first().map(|e| &e.event)
    else {
        panic!("no helper sent in {events:#?}")
    };
    assert_eq!(target, "astronaut0");
    eprintln!("help message to the rescuer's new goto: {latency_ms:.3} ms");
    assert!(
        *latency_ms < 100.0,
        "the rescuer is redirected at once, not after the re-plan"
    );
    let asked_at = having(
        &events,
        |e| matches!(e, ExecEvent::HelpRequested { astronaut, .. } if astronaut == "astronaut0"),
    )
    .first()
    .map(|e| e.t_s)
    .unwrap_or_else(|| panic!("no emergency call in {events:#?}"));
    // At 30 s the astronaut usually stands where its first goto took it (it waits
    // there for rover1, its partner in t10), and help must go there. On a loaded
    // machine the first plan can come late and the astronaut still walks: then
    // help must go to a point of that walk.
    let walk = walk_of(&m, &events, "astronaut0", asked_at);
    let rescuer_sent_to = events
        .iter()
        .filter(|e| e.t_s >= asked_at)
        .find_map(|e| match &e.event {
            ExecEvent::Dispatched {
                agent: a, command, ..
            } if a == agent => goto_target(command),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{agent} got no goto after the call: {events:#?}"));
    let off = match standing_at(&events, "astronaut0", asked_at) {
        Some(at) => distance(rescuer_sent_to, at),
        None => distance_to_segment(rescuer_sent_to, walk),
    };
    assert!(
        off < 1.0,
        "{agent} is sent to {rescuer_sent_to:?}, {off:.1} m from the astronaut on {walk:?}"
    );
    let arrived = having(&events, |e| matches!(e, ExecEvent::HelpArrived { .. }));
    let Some((
        arrived_at,
        ExecEvent::HelpArrived {
            agent: a,
            target,
            wait_s,
        },
    )) = arrived.first().map(|e| (e.t_s, &e.event))
    else {
        panic!("the rescuer never reached the astronaut: {events:#?}")
    };
    assert_eq!((a, target.as_str()), (agent, "astronaut0"));
    assert!(
        arrived_at >= asked_at && *wait_s >= 0.0,
        "arrived {arrived_at} s, called {asked_at} s"
    );
    assert!(replanned_for(&events, &ReplanReason::Emergency));
    assert!(
        summary
            .replan_budgets
            .iter()
            .any(|(r, b)| *r == ReplanReason::Emergency && *b == 0.5)
    );
    // The rest of the team finishes the emergency plan: every task of it is done.
    let (applied_at, planned) = last_plan_since(&events, asked_at);
    let done_after = done_tasks(&events)
        .iter()
        .filter(|(t, _)| *t >= applied_at)
        .count();
    assert!(
        planned > 0 && done_after >= planned,
        "{done_after} tasks done after the emergency plan of {planned}: {events:#?}"
    );
    assert_eq!(summary.tasks_done, done_tasks(&events).len());
}

/// Where `agent` walks from and to at `at_s`: its last goto's target and the one
/// before (or its scenario start).
fn walk_of(
    m: &basestation::mission::Mission,
    events: &[basestation::executive::TimedEvent],
    agent: &str,
    at_s: f64,
) -> [[f64; 2]; 2] {
    let start = m
        .scenario
        .agents
        .iter()
        .find(|a| a.id == agent)
        .map(|a| a.position)
        .unwrap_or_else(|| panic!("no {agent} in the scenario"));
    let targets: Vec<[f64; 2]> = events
        .iter()
        .filter(|e| e.t_s <= at_s)
        .filter_map(|e| match &e.event {
            ExecEvent::Dispatched {
                agent: a, command, ..
            } if a == agent => goto_target(command),
            _ => None,
        })
        .collect();
    match targets.as_slice() {
        [] => [start, start],
        [to] => [start, *to],
        [.., from, to] => [*from, *to],
    }
}

/// Distance from `p` to the segment `ends`, metres.
fn distance_to_segment(p: [f64; 2], [a, b]: [[f64; 2]; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    distance(p, [a[0] + t * dx, a[1] + t * dy])
}

/// The time and task count of the last plan applied at or after `since_s`.
fn last_plan_since(events: &[basestation::executive::TimedEvent], since_s: f64) -> (f64, usize) {
    events
        .iter()
        .rev()
        .filter(|e| e.t_s >= since_s)
        .find_map(|e| match &e.event {
            ExecEvent::PlanApplied { tasks, .. } => Some((e.t_s, *tasks)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no plan after {since_s} s: {events:#?}"))
}

#[test]
fn an_astronaut_leaving_the_plan_gets_no_more_work_and_the_others_finish() {
    let mut m = mission("thesis-24", 25.0);
    script(&mut m, "astronaut0", 20.0, SimEventKind::Leave);
    let (summary, events) = run(&m, None);
    let left = having(&events, |e| matches!(e, ExecEvent::AstronautLeft { .. }));
    let left_at = left
        .first()
        .map(|e| e.t_s)
        .unwrap_or_else(|| panic!("no departure in {events:#?}"));
    assert!(replanned_for(&events, &ReplanReason::AstronautLeft));
    let later = events
        .iter()
        .filter(|e| e.t_s > left_at)
        .any(|e| matches!(&e.event, ExecEvent::Dispatched { agent, .. } if agent == "astronaut0"));
    assert!(!later, "nothing is dispatched to an astronaut who left");
    // The remaining agents finish what the last plan gave them, the astronaut's old
    // tasks included.
    let (applied_at, planned) = events
        .iter()
        .rev()
        .filter(|e| e.t_s >= left_at)
        .find_map(|e| match &e.event {
            ExecEvent::PlanApplied { tasks, .. } => Some((e.t_s, *tasks)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no plan after the departure: {events:#?}"));
    let done_after = events
        .iter()
        .filter(|e| e.t_s >= applied_at && matches!(e.event, ExecEvent::TaskDone { .. }))
        .count();
    assert!(
        done_after >= planned,
        "{done_after} tasks done after the last plan of {planned}"
    );
    assert!(summary.tasks_done > 0);
}

#[test]
fn an_agent_killed_mid_mission_is_lost_and_the_team_replans_without_it() {
    let mut m = mission("thesis-24", 25.0);
    m.monitor.agent_timeout_s = 0.5;
    m.monitor.heartbeat_s = 0.2;
    script(&mut m, "rover2", 15.0, SimEventKind::Die);
    let log = log_path("agent-dies");
    let (summary, events) = run(&m, Some(&log));
    let plans = basestation::mission_log::summarize_file(&log)
        .expect("the log reads back")
        .plans;
    let _ = std::fs::remove_file(&log);
    let lost = having(
        &events,
        |e| matches!(e, ExecEvent::AgentLost { agent } if agent == "rover2"),
    );
    let lost_at = lost
        .first()
        .map(|e| e.t_s)
        .unwrap_or_else(|| panic!("rover2 never lost: {events:#?}"));
    assert!(replanned_for(&events, &ReplanReason::AgentLost));
    let later = events
        .iter()
        .filter(|e| e.t_s > lost_at)
        .any(|e| matches!(&e.event, ExecEvent::Dispatched { agent, .. } if agent == "rover2"));
    assert!(!later, "nothing is dispatched to a lost agent");
    // Every task the first plan gave rover2 and that was not done when the team
    // was re-planned is, in the re-plan, either given to others and then done by
    // them, or left undone with a reason.
    let (applied_at, planned) = last_plan_since(&events, lost_at);
    let [first, replan] = plans.as_slice() else {
        panic!("two plans logged, the first and the re-plan: {plans:#?}")
    };
    assert!(
        tasks_of(replan, "rover2").is_empty(),
        "the re-plan gives rover2 nothing: {replan:#}"
    );
    let done = done_tasks(&events);
    let orphans: Vec<String> = tasks_of(first, "rover2")
        .into_iter()
        .filter(|t| !done.iter().any(|(at, d)| d == t && *at < applied_at))
        .collect();
    assert!(!orphans.is_empty(), "rover2 had work left when it died");
    let unassigned = replan["unassigned"].as_array().cloned().unwrap_or_default();
    for task in &orphans {
        let reason = unassigned
            .iter()
            .find(|u| u["task"] == task.as_str())
            .and_then(|u| u["reason"].as_str());
        match reason {
            Some(reason) => assert!(!reason.is_empty(), "{task} left undone without a reason"),
            None => {
                assert!(
                    done.iter().any(|(at, d)| d == task && *at >= applied_at),
                    "rover2's {task} is in the re-plan but never done: {events:#?}"
                );
                let (_, coalition) = started_by(&events, task).expect("a done task started");
                assert!(
                    !coalition.iter().any(|a| a == "rover2"),
                    "{task} done by {coalition:?}"
                );
            }
        }
    }
    let redone = orphans
        .iter()
        .filter(|t| done.iter().any(|(at, d)| d == *t && *at >= applied_at))
        .count();
    assert!(
        redone > 0,
        "some of rover2's work is done by others: {orphans:?}"
    );
    let done_after = done.iter().filter(|(t, _)| *t >= applied_at).count();
    assert!(
        done_after >= planned,
        "{done_after} tasks done after the re-plan of {planned}"
    );
    assert_eq!(summary.tasks_done, done.len());
}

#[test]
fn a_failed_task_is_replanned_and_done_on_the_retry() {
    let mut m = mission("thesis-base", 20.0);
    m.monitor.max_task_retries = 1;
    script(&mut m, "rover2", 0.0, SimEventKind::FailNextTask);
    let (summary, events) = run(&m, None);
    let failed = having(
        &events,
        |e| matches!(e, ExecEvent::TaskFailed { agent, .. } if agent == "rover2"),
    );
    let Some(ExecEvent::TaskFailed { task, attempt, .. }) = failed.first().map(|e| &e.event) else {
        panic!("no failure in {events:#?}")
    };
    assert_eq!(*attempt, 1);
    assert!(replanned_for(&events, &ReplanReason::TaskFailed));
    let done = having(
        &events,
        |e| matches!(e, ExecEvent::TaskDone { task: t, .. } if t == task),
    );
    assert_eq!(done.len(), 1, "the failed task is done on its retry");
    assert!(summary.abandoned.is_empty());
}

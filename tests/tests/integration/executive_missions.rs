//! Whole missions over loopback TCP with simulated agents: the plan completes, and the
//! thesis's contingencies (4.2.4) on the 24-task case are handled.

use basestation::executive::{ExecEvent, ReplanReason};
use basestation::mission::SimEventKind;

use super::executive_harness::{having, mission, replanned_for, run, script};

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
    let arrived = having(&events, |e| matches!(e, ExecEvent::HelpArrived { .. }));
    assert!(
        matches!(arrived.first().map(|e| &e.event), Some(ExecEvent::HelpArrived { agent: a, .. }) if a == agent),
        "the rescuer reaches the astronaut: {events:#?}"
    );
    assert!(replanned_for(&events, &ReplanReason::Emergency));
    assert!(
        summary
            .replan_budgets
            .iter()
            .any(|(r, b)| *r == ReplanReason::Emergency && *b == 0.5)
    );
    assert!(summary.tasks_done > 0);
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
    let (summary, events) = run(&m, None);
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
    assert!(summary.tasks_done > 0);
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

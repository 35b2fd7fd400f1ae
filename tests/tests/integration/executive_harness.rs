//! Shared helpers of the executive's mission tests: a mission over loopback TCP with a
//! simulated agent per scenario agent, every event collected.

use std::time::Duration;

use basestation::demo::run_with_sim_agents;
use basestation::executive::{ExecEvent, MissionSummary, ReplanReason, TimedEvent};
use basestation::mission::{Mission, SimEvent, SimEventKind};

/// Wall time any one mission test may take before it fails.
pub const WALL_LIMIT: Duration = Duration::from_secs(25);

/// A loopback mission of a built-in scenario with short planner budgets.
pub fn mission(scenario: &str, speedup: f64) -> Mission {
    let s = basestation::planner::builtin::scenario(scenario)
        .unwrap_or_else(|| panic!("no built-in scenario {scenario}"));
    let mut m = Mission::loopback(s, speedup);
    m.planner.initial_s = 0.5;
    m.planner.replan_s = 0.5;
    m.planner.emergency_s = 0.5;
    m
}

/// Adds a scripted event.
pub fn script(m: &mut Mission, agent: &str, at_s: f64, kind: SimEventKind) {
    m.sim.events.push(SimEvent {
        agent: agent.into(),
        at_s,
        kind,
    });
}

/// Runs the mission to its end and returns its summary and every event.
pub fn run(m: &Mission, log: Option<&std::path::Path>) -> (MissionSummary, Vec<TimedEvent>) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let mut events = Vec::new();
    let summary = rt
        .block_on(run_with_sim_agents(m, log, WALL_LIMIT, |e| {
            events.push(e.clone())
        }))
        .unwrap_or_else(|e| panic!("mission did not complete: {e}\nevents: {events:#?}"));
    (summary, events)
}

/// The events of one kind.
pub fn having<'a>(
    events: &'a [TimedEvent],
    pred: impl Fn(&ExecEvent) -> bool + 'a,
) -> Vec<&'a TimedEvent> {
    events.iter().filter(|e| pred(&e.event)).collect()
}

/// Whether a plan was applied for `reason`.
pub fn replanned_for(events: &[TimedEvent], reason: &ReplanReason) -> bool {
    events
        .iter()
        .any(|e| matches!(&e.event, ExecEvent::PlanApplied { reason: r, .. } if r == reason))
}

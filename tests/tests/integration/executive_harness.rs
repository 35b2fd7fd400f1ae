//! Shared helpers of the executive's mission tests: a mission over loopback TCP with a
//! simulated agent per scenario agent, every event collected.

use std::time::Duration;

use basestation::demo::run_with_sim_agents;
use basestation::executive::{ExecEvent, MissionSummary, ReplanReason, TimedEvent};
use basestation::ids::AgentId;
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

/// The point of a `goto (x, y)` command as the executive describes it.
pub fn goto_target(command: &str) -> Option<[f64; 2]> {
    let inner = command.strip_prefix("goto (")?.strip_suffix(')')?;
    let (x, y) = inner.split_once(',')?;
    Some([x.trim().parse().ok()?, y.trim().parse().ok()?])
}

/// Distance between two points, metres.
pub fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Where `agent` stands at mission time `at_s`: the target of the last goto sent
/// to it before then, when it arrived there before then too; `None` while it walks
/// (or before its first goto).
pub fn standing_at(events: &[TimedEvent], agent: &str, at_s: f64) -> Option<[f64; 2]> {
    let (sent_at, target) = events
        .iter()
        .rev()
        .filter(|e| e.t_s <= at_s)
        .find_map(|e| match &e.event {
            ExecEvent::Dispatched {
                agent: a, command, ..
            } if a == agent => goto_target(command).map(|p| (e.t_s, p)),
            _ => None,
        })?;
    let arrived = events.iter().any(|e| {
        e.t_s >= sent_at
            && e.t_s <= at_s
            && matches!(&e.event, ExecEvent::Arrived { agent: a, .. } if a == agent)
    });
    arrived.then_some(target)
}

/// The ids of the tasks a logged plan (`/executive/plan`, the planner's output
/// format) gives `agent`, alone or in a coalition.
pub fn tasks_of(plan: &serde_json::Value, agent: &str) -> Vec<String> {
    let mut tasks: Vec<String> = plan["actions"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|a| a["task"].is_string())
        .filter(|a| {
            a["agents"]
                .as_array()
                .is_some_and(|ids| ids.iter().any(|id| id == agent))
        })
        .filter_map(|a| a["task"].as_str().map(str::to_owned))
        .collect();
    tasks.sort();
    tasks.dedup();
    tasks
}

/// The tasks done, with the mission time of each.
pub fn done_tasks(events: &[TimedEvent]) -> Vec<(f64, &str)> {
    events
        .iter()
        .filter_map(|e| match &e.event {
            ExecEvent::TaskDone { task, .. } => Some((e.t_s, task.as_str())),
            _ => None,
        })
        .collect()
}

/// The coalition that started `task` last, with the start time.
pub fn started_by<'a>(events: &'a [TimedEvent], task: &str) -> Option<(f64, &'a [AgentId])> {
    events.iter().rev().find_map(|e| match &e.event {
        ExecEvent::TaskStarted { task: t, agents } if t == task => Some((e.t_s, agents.as_slice())),
        _ => None,
    })
}

/// A mission log path in the temporary directory, unique to this test process.
pub fn log_path(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("executive-{name}-{}.mcap", std::process::id()))
}

//! `basestation demo`: a whole mission on this machine with nothing to install — the
//! executive, the planner and a simulated agent for every agent of the scenario, over
//! real loopback sockets, with an astronaut emergency part-way (thesis 4.2.4). With
//! [`DemoOptions::real_rover`] one rover of the scenario runs on the real stack
//! instead: hal-sim's devices and `rover-fw run` as child processes
//! ([`real_rover`]), so the mission clock runs at 1x.

pub mod real_rover;

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::net::TcpListener;
use tokio::sync::{broadcast, watch};

use crate::executive::{ExecEvent, MissionSummary, Observers, Snapshot, TimedEvent, run_mission};
use crate::ids::TaskId;
use crate::mission::{Mission, SimEvent, SimEventKind};
use crate::mission_log::MissionLog;
use crate::planner::builtin;
use crate::planner::scenario::{AgentKind, Scenario};
use crate::sim_agent;
pub use real_rover::{Point, RealRover, RealRoverError, RealRoverReport};

/// How often the demo prints where its real rover is, wall time.
const PROGRESS_PERIOD: Duration = Duration::from_secs(5);

/// What `demo` runs.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Built-in scenario name or scenario file.
    pub scenario: String,
    /// Seed of the simulated agents and the planner.
    pub seed: u64,
    /// Mission clock speed-up applied to every simulated agent; 1 with a real rover.
    pub speedup: f64,
    /// Run the scenario's first rover on the real stack (hal-sim and `rover-fw
    /// run` as child processes) instead of simulating it.
    pub real_rover: bool,
    /// Mission time of the first astronaut's emergency, s; `None` for none.
    pub emergency_at_s: Option<f64>,
    /// Mission log file, if any.
    pub log: Option<PathBuf>,
    /// Print every event as it happens.
    pub verbose: bool,
    /// Give up after this much wall time.
    pub wall_limit: Duration,
    /// Ends the mission early when it turns true, as Ctrl-C ends `run`: the summary
    /// is logged and the log closed. `None`: the mission runs to its end.
    pub stop: Option<watch::Receiver<bool>>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            scenario: "thesis-base".into(),
            seed: 1,
            speedup: 10.0,
            real_rover: false,
            emergency_at_s: Some(20.0),
            log: None,
            verbose: true,
            wall_limit: Duration::from_secs(120),
            stop: None,
        }
    }
}

/// Why the demo could not run to its end.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DemoError {
    /// No such scenario.
    #[error("no scenario file {0} and no built-in scenario of that name - built-ins are: {names}", names = builtin::NAMES.join(", "))]
    UnknownScenario(String),
    /// The scenario file is bad.
    #[error(transparent)]
    Scenario(#[from] crate::planner::scenario::ScenarioError),
    /// Loopback sockets are unavailable.
    #[error("cannot listen on loopback: {0}")]
    Listen(std::io::Error),
    /// The log could not be created.
    #[error(transparent)]
    Log(#[from] crate::mission_log::LogError),
    /// The scenario's `[state]` disables every agent.
    #[error("state.disabled names every agent of the scenario: nobody is left to simulate")]
    EveryAgentDisabled,
    /// The mission did not end in time.
    #[error("the mission did not end within {0:?} of wall time")]
    Timeout(Duration),
    /// The executive failed.
    #[error(transparent)]
    Run(#[from] crate::executive::RunError),
    /// The real rover could not be started or read.
    #[error(transparent)]
    RealRover(#[from] RealRoverError),
    /// Ctrl-C or SIGTERM came while the real rover was starting.
    #[error("stopped before the mission started (the real rover was starting)")]
    StoppedBeforeStart,
    /// A real rover cannot keep up with a sped-up mission clock.
    #[error("a real rover runs at 1x, not at speed-up {0} - drop --speedup or add --sim-only")]
    RealRoverSpeedup(f64),
}

/// How the demo ended: the mission's summary, and the real rover's end.
#[derive(Debug, Clone)]
pub struct DemoSummary {
    /// The executive's summary.
    pub mission: MissionSummary,
    /// The rovers on the real stack: what each believed against hal-sim's truth.
    pub real_rovers: Vec<RealRoverReport>,
}

/// The scenario named by `arg`: a built-in, or a file.
pub fn load_scenario(arg: &str) -> Result<Scenario, DemoError> {
    if let Some(s) = builtin::scenario(arg) {
        return Ok(s);
    }
    let path = std::path::Path::new(arg);
    if !path.exists() {
        return Err(DemoError::UnknownScenario(arg.into()));
    }
    Ok(Scenario::load(path)?)
}

/// A scenario's `[state]` as a fresh mission starts from it: what [`demo_mission`]
/// runs. The executive plans from the mission as it sees it, so each part of the
/// state becomes something it sees.
#[derive(Debug, Clone, PartialEq)]
pub struct StartState {
    /// The scenario without its tasks done (the `after` they satisfied dropped) and
    /// without its disabled agents, its `[state]` empty.
    pub scenario: Scenario,
    /// Each open help request as the astronaut's call at mission time 0.
    pub events: Vec<SimEvent>,
    /// What was applied, for the person watching; `None` when `[state]` is empty.
    pub note: Option<String>,
}

impl StartState {
    /// `scenario`'s state applied: a task done is not done again, a disabled agent
    /// takes no part, an open request for help is asked for from the start.
    pub fn of(mut scenario: Scenario) -> Self {
        let state = std::mem::take(&mut scenario.state);
        let done = &state.done;
        scenario.tasks.retain(|t| !done.contains(&t.id));
        for t in &mut scenario.tasks {
            t.after.retain(|p| !done.contains(p));
        }
        scenario.agents.retain(|a| !state.disabled.contains(&a.id));
        let events: Vec<SimEvent> = state
            .help
            .iter()
            .filter(|h| !state.disabled.contains(&h.astronaut))
            .map(|h| SimEvent {
                agent: h.astronaut.clone(),
                at_s: 0.0,
                kind: if h.is_emergency() {
                    SimEventKind::Emergency
                } else {
                    SimEventKind::ToolHelp(h.kind.clone())
                },
            })
            .collect();
        let mut parts = Vec::new();
        if !done.is_empty() {
            parts.push(format!("done, not planned again: {}", done.join(", ")));
        }
        if !state.disabled.is_empty() {
            parts.push(format!("disabled, left out: {}", state.disabled.join(", ")));
        }
        for e in &events {
            let what = match &e.kind {
                SimEventKind::ToolHelp(c) => format!("asks for {c}"),
                _ => "has an emergency".to_string(),
            };
            parts.push(format!("{} {what} from the start", e.agent));
        }
        let note = (!state.is_empty()).then(|| format!("demo: from [state]: {}", parts.join("; ")));
        StartState {
            scenario,
            events,
            note,
        }
    }
}

/// The demo's mission: loopback TCP, short planner budgets, the scenario's `[state]`
/// applied ([`StartState`]) and the scripted emergency, which goes to the first
/// astronaut without a request open already.
pub fn demo_mission(opts: &DemoOptions, scenario: Scenario) -> Mission {
    let start = StartState::of(scenario);
    let mut mission = Mission::loopback(start.scenario, opts.speedup);
    mission.planner.initial_s = 1.0;
    mission.planner.replan_s = 1.0;
    mission.planner.seed = opts.seed;
    mission.sim.seed = opts.seed;
    mission.sim.events.extend(start.events);
    let asking: Vec<String> = mission.sim.events.iter().map(|e| e.agent.clone()).collect();
    if let (Some(at_s), Some(astronaut)) = (
        opts.emergency_at_s,
        mission
            .scenario
            .agents
            .iter()
            .find(|a| a.kind == AgentKind::Astronaut && !asking.contains(&a.id)),
    ) {
        mission.sim.events.push(SimEvent {
            agent: astronaut.id.clone(),
            at_s,
            kind: SimEventKind::Emergency,
        });
    }
    mission
}

/// Runs the demo; progress goes to `out` line by line.
pub async fn run_demo(opts: &DemoOptions, out: impl FnMut(&str)) -> Result<DemoSummary, DemoError> {
    let mut out = out;
    let mission = prepare_mission(opts, &mut out)?;
    run_demo_mission(opts, &mission, |_| {}, out).await
}

/// The mission of `opts.scenario` by [`demo_mission`], refused when its `[state]`
/// leaves nobody to act; what the state changes goes to `out`.
pub fn prepare_mission(
    opts: &DemoOptions,
    out: &mut impl FnMut(&str),
) -> Result<Mission, DemoError> {
    let scenario = load_scenario(&opts.scenario)?;
    let start = StartState::of(scenario.clone());
    if start.scenario.agents.is_empty() {
        return Err(DemoError::EveryAgentDisabled);
    }
    if let Some(note) = start.note {
        out(&note);
    }
    Ok(demo_mission(opts, scenario))
}

/// [`run_demo`] of a mission the caller prepared from [`demo_mission`] (the web UI
/// adds keys); `on_ready` receives the observers as soon as the mission is up. With
/// [`DemoOptions::real_rover`], hal-sim and the rover are started (and their ready
/// lines awaited) before the mission, and ended when it is over, however it ends.
pub async fn run_demo_mission(
    opts: &DemoOptions,
    mission: &Mission,
    on_ready: impl FnOnce(Observers),
    mut out: impl FnMut(&str),
) -> Result<DemoSummary, DemoError> {
    if opts.real_rover && mission.speedup != 1.0 {
        return Err(DemoError::RealRoverSpeedup(mission.speedup));
    }
    let listener = TcpListener::bind(("127.0.0.1", 0))
        .await
        .map_err(DemoError::Listen)?;
    out(&format!(
        "demo: scenario {} ({} agents, {} tasks), speed-up {}x, seed {}",
        mission.scenario.name,
        mission.scenario.agents.len(),
        mission.scenario.tasks.len(),
        mission.speedup,
        opts.seed
    ));
    let stop = opts.stop.clone().map(|mut rx| async move {
        // A closed channel is no request to stop.
        if rx.wait_for(|stop| *stop).await.is_err() {
            std::future::pending::<()>().await;
        }
    });
    let shutdown = async move {
        match stop {
            Some(stop) => stop.await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(shutdown);
    let real = if opts.real_rover {
        let addr = listener.local_addr().map_err(DemoError::Listen)?;
        let agent = RealRover::pick(&mission.scenario)?;
        let start = RealRover::start(&mission.scenario, agent, addr, opts.seed, &mut out);
        tokio::select! {
            real = start => Some(real?),
            // Ctrl-C while the children start: dropping `start` ends them.
            () = &mut shutdown => None,
        }
    } else {
        None
    };
    if opts.real_rover && real.is_none() {
        return Err(DemoError::StoppedBeforeStart);
    }
    let snapshot: Arc<Mutex<Option<watch::Receiver<Snapshot>>>> = Arc::default();
    let kept = Arc::clone(&snapshot);
    let on_ready = move |obs: Observers| {
        if let Ok(mut kept) = kept.lock() {
            *kept = Some(obs.snapshot.clone());
        }
        on_ready(obs);
    };
    let run = Run {
        listener,
        mission,
        log_path: opts.log.as_deref(),
        wall_limit: opts.wall_limit,
        real: real.as_ref().map(|r| r.name().to_owned()),
    };
    let mut real_tasks = RealTasks::default();
    let summary = run
        .until(shutdown, on_ready, |seen| match seen {
            Seen::Event(e) => {
                if let Some(real) = &real {
                    real_tasks.note(real.name(), &e.event);
                }
                if opts.verbose
                    || !matches!(
                        e.event,
                        ExecEvent::Dispatched { .. } | ExecEvent::Arrived { .. }
                    )
                {
                    out(&render(e));
                }
            }
            Seen::Tick => {
                if let Some(real) = &real {
                    out(&progress(
                        real,
                        &believed(&snapshot, real.name()),
                        &real_tasks,
                    ));
                }
            }
        })
        .await?;
    let mut real_rovers = Vec::new();
    if let Some(real) = real {
        let believed = believed(&snapshot, real.name()).map(|(p, _)| p);
        let truth = real.truth()?;
        real_rovers.push(RealRoverReport {
            name: real.name().to_owned(),
            believed: believed.unwrap_or(truth),
            truth,
            tasks_done: real_tasks.done,
        });
        // Dropped here: the rover and hal-sim end, the scratch directory goes.
    }
    Ok(DemoSummary {
        mission: summary,
        real_rovers,
    })
}

/// The tasks the real rover took part in, and how many of them were done.
#[derive(Default)]
struct RealTasks {
    started: HashSet<TaskId>,
    done: usize,
}

impl RealTasks {
    fn note(&mut self, rover: &str, event: &ExecEvent) {
        match event {
            ExecEvent::TaskStarted { task, agents } if agents.iter().any(|a| a == rover) => {
                self.started.insert(task.clone());
            }
            ExecEvent::TaskDone { task, .. } if self.started.remove(task) => self.done += 1,
            _ => {}
        }
    }
}

/// The real rover's last reported position and the mission time, if the executive
/// has heard from it.
fn believed(
    snapshot: &Mutex<Option<watch::Receiver<Snapshot>>>,
    rover: &str,
) -> Option<(Point, f64)> {
    let kept = snapshot.lock().ok()?;
    let snap = kept.as_ref()?.borrow();
    let agent = snap.agents.iter().find(|a| a.id == rover)?;
    Some((
        Point {
            x: agent.position[0],
            y: agent.position[1],
        },
        snap.mission_s,
    ))
}

/// One progress line of the real rover: where it believes it is, where hal-sim
/// says it is.
fn progress(real: &RealRover, believed: &Option<(Point, f64)>, tasks: &RealTasks) -> String {
    let truth = real.truth().map_or_else(
        |e| format!("truth unknown ({e})"),
        |t| format!("truly ({:.2}, {:.2})", t.x, t.y),
    );
    match believed {
        Some((p, t_s)) => format!(
            "[{t_s:>7.1} s] {}: believes ({:.2}, {:.2}), {truth}; {} tasks done",
            real.name(),
            p.x,
            p.y,
            tasks.done
        ),
        None => format!("{}: not heard from yet, {truth}", real.name()),
    }
}

/// Runs `mission` with a simulated agent for each of its agents over loopback TCP,
/// handing every event to `on_event`.
pub async fn run_with_sim_agents(
    mission: &Mission,
    log_path: Option<&std::path::Path>,
    wall_limit: Duration,
    on_event: impl FnMut(&TimedEvent),
) -> Result<MissionSummary, DemoError> {
    let listener = TcpListener::bind(("127.0.0.1", 0))
        .await
        .map_err(DemoError::Listen)?;
    run_with_sim_agents_on(listener, mission, log_path, wall_limit, on_event).await
}

/// [`run_with_sim_agents`] on a listener the caller bound (to know its address).
pub async fn run_with_sim_agents_on(
    listener: TcpListener,
    mission: &Mission,
    log_path: Option<&std::path::Path>,
    wall_limit: Duration,
    on_event: impl FnMut(&TimedEvent),
) -> Result<MissionSummary, DemoError> {
    run_with_sim_agents_observed(listener, mission, log_path, wall_limit, |_| {}, on_event).await
}

/// [`run_with_sim_agents_on`], handing the mission's observers to `on_ready` as
/// soon as the mission is up (the web UI serves them).
pub async fn run_with_sim_agents_observed(
    listener: TcpListener,
    mission: &Mission,
    log_path: Option<&std::path::Path>,
    wall_limit: Duration,
    on_ready: impl FnOnce(Observers),
    on_event: impl FnMut(&TimedEvent),
) -> Result<MissionSummary, DemoError> {
    let run = Run {
        listener,
        mission,
        log_path,
        wall_limit,
        real: None,
    };
    let mut on_event = on_event;
    run.until(std::future::pending(), on_ready, |seen| {
        if let Seen::Event(e) = seen {
            on_event(e);
        }
    })
    .await
}

/// What [`Run::until`] hands on: an event, or a tick of the progress clock.
enum Seen<'a> {
    Event(&'a TimedEvent),
    Tick,
}

/// A mission with a simulated agent for each of its agents but the real one,
/// ready to run.
struct Run<'a> {
    listener: TcpListener,
    mission: &'a Mission,
    log_path: Option<&'a std::path::Path>,
    wall_limit: Duration,
    /// The agent on the real stack, which connects by itself: no simulated agent.
    real: Option<String>,
}

impl Run<'_> {
    /// Runs until the mission ends, `shutdown` completes or the wall limit passes.
    /// Each way the executive ends the mission itself, so the log gets its summary
    /// and its footer; past the wall limit the result is [`DemoError::Timeout`].
    async fn until(
        self,
        shutdown: impl std::future::Future<Output = ()>,
        on_ready: impl FnOnce(Observers),
        mut on_event: impl FnMut(Seen<'_>),
    ) -> Result<MissionSummary, DemoError> {
        let Run {
            listener,
            mission,
            log_path,
            wall_limit,
            real,
        } = self;
        let addr = listener.local_addr().map_err(DemoError::Listen)?;
        let (log, writer) = match log_path {
            Some(p) => {
                let (l, w) = MissionLog::create(p)?;
                (l, Some(w))
            }
            None => (MissionLog::disabled(), None),
        };
        let (events_tx, mut events_rx) = tokio::sync::mpsc::unbounded_channel();
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let mut agents = Vec::new();
        for a in &mission.scenario.agents {
            if real.as_deref() == Some(a.id.as_str()) {
                continue;
            }
            let (m, id, mut stop) = (mission.clone(), a.id.clone(), stop_rx.clone());
            agents.push(tokio::spawn(async move {
                sim_agent::run(&m, &id, addr, async move {
                    let _ = stop.changed().await;
                })
                .await
            }));
        }
        let (timed_out_tx, mut timed_out) = watch::channel(false);
        let shutdown = async move {
            tokio::select! {
                () = shutdown => {}
                _ = timed_out.changed() => {}
            }
        };
        let run = run_mission(mission, listener, log.clone(), shutdown, |obs| {
            let mut rx = obs.events.subscribe();
            on_ready(obs);
            tokio::spawn(async move {
                loop {
                    let e = match rx.recv().await {
                        Ok(e) => e,
                        // A slow terminal misses some lines, never the rest of them.
                        Err(broadcast::error::RecvError::Lagged(n)) => {
                            tracing::warn!("{n} events not shown (the terminal fell behind)");
                            continue;
                        }
                        Err(broadcast::error::RecvError::Closed) => break,
                    };
                    if events_tx.send(e).is_err() {
                        break;
                    }
                }
            });
        });
        tokio::pin!(run);
        let deadline = tokio::time::sleep(wall_limit);
        tokio::pin!(deadline);
        let mut ticks = tokio::time::interval(PROGRESS_PERIOD);
        ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        ticks.reset();
        let result = loop {
            tokio::select! {
                r = &mut run => break r.map_err(DemoError::from),
                Some(e) = events_rx.recv() => on_event(Seen::Event(&e)),
                _ = ticks.tick(), if real.is_some() => on_event(Seen::Tick),
                () = &mut deadline, if !*timed_out_tx.borrow() => {
                    let _ = timed_out_tx.send(true);
                }
            }
        };
        let result = if *timed_out_tx.borrow() {
            result.and(Err(DemoError::Timeout(wall_limit)))
        } else {
            result
        };
        while let Ok(e) = events_rx.try_recv() {
            on_event(Seen::Event(&e));
        }
        let _ = stop_tx.send(true);
        for a in agents {
            let _ = a.await;
        }
        drop(log);
        if let Some(w) = writer {
            w.finish()?;
        }
        result
    }
}

/// One event as a terminal line.
pub fn render(e: &TimedEvent) -> String {
    let what = match &e.event {
        ExecEvent::PlanStarted { reason, budget_s } => {
            format!("planning ({reason:?}, {budget_s} s budget)")
        }
        ExecEvent::PlanApplied {
            reason,
            tasks,
            makespan_s,
            planning_ms,
        } => {
            format!(
                "plan ({reason:?}): {tasks} tasks, makespan {makespan_s:.1} s, found in {planning_ms:.0} ms"
            )
        }
        ExecEvent::Dispatched { agent, command, .. } => format!("{agent}: {command}"),
        ExecEvent::HelperSent {
            agent,
            target,
            latency_ms,
        } => {
            format!("{agent} sent to {target} ({latency_ms:.1} ms after the help message)")
        }
        other => serde_json::to_string(other).unwrap_or_default(),
    };
    format!("[{:>7.1} s] {what}", e.t_s)
}

/// The summary lines of the real rovers: believed against true position.
pub fn real_rover_lines(real: &[RealRoverReport]) -> Vec<String> {
    real.iter()
        .map(|r| {
            format!(
                "{} (real stack): believed ({:.2}, {:.2}), truly ({:.2}, {:.2}), error {:.2} m, {} tasks done",
                r.name, r.believed.x, r.believed.y, r.truth.x, r.truth.y, r.error_m(), r.tasks_done
            )
        })
        .collect()
}

/// The summary lines that end the demo.
pub fn summary_lines(s: &MissionSummary) -> Vec<String> {
    let mut lines = vec![
        format!("tasks done: {} of {}", s.tasks_done, s.tasks_total),
        format!(
            "makespan: planned {:.1} s, actual {:.1} s",
            s.planned_makespan_s, s.actual_makespan_s
        ),
        format!("re-plans: {}", s.replans),
    ];
    for (reason, budget) in &s.replan_budgets {
        lines.push(format!("  {reason:?} with a {budget} s budget"));
    }
    if !s.abandoned.is_empty() {
        lines.push(format!("given up: {}", s.abandoned.join(", ")));
    }
    lines
}

/// The `--json` last line: the mission's figures and, for each rover on the real
/// stack, `{name, believed: {x, y}, truth: {x, y}, tasks_done}`.
pub fn summary_json(s: &DemoSummary) -> String {
    let m = &s.mission;
    serde_json::json!({
        "tasks_done": m.tasks_done,
        "tasks_total": m.tasks_total,
        "planned_makespan_s": m.planned_makespan_s,
        "actual_makespan_s": m.actual_makespan_s,
        "replans": m.replans,
        "real_rovers": s.real_rovers,
    })
    .to_string()
}

//! Executive figures over real loopback sockets, printed for the record:
//!
//! 1. help message to the rescuer's new Goto, p50/p99, measured at the agents' end;
//! 2. executive CPU and dispatch latency with many agents updating at 30 Hz, the
//!    agents running in a child process so the CPU figure is the executive's own.
//!
//! `cargo run --release -p basestation --example executive_bench [-- --agents N --seconds S --log FILE]`

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use basestation::executive::{ExecEvent, ReplanReason, run_mission};
use basestation::link::Connection;
use basestation::mission::Mission;
use basestation::mission_log::MissionLog;
use basestation::planner::scenario::{AgentKind, AgentSpec, Scenario, TaskSpec};
use protocol::{AstronautStatus, HelpType, ToAgent, ToExecutive, Update};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;

type AgentConn = Connection<TcpStream, ToExecutive, ToAgent>;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let get = |flag: &str, default: f64| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let rt = tokio::runtime::Runtime::new()?;
    if let Some(i) = args.iter().position(|a| a == "--clients") {
        let addr: SocketAddr = args.get(i + 1).map_or("", String::as_str).parse()?;
        return rt.block_on(clients(
            addr,
            get("--agents", 100.0) as usize,
            get("--seconds", 10.0),
        ));
    }
    rt.block_on(help_latency(200))?;
    let log = args
        .iter()
        .position(|a| a == "--log")
        .and_then(|i| args.get(i + 1))
        .map(std::path::PathBuf::from);
    rt.block_on(many_agents(
        get("--agents", 100.0) as usize,
        get("--seconds", 10.0),
        log,
    ))
}

fn rover(id: String, at: [f64; 2]) -> AgentSpec {
    AgentSpec {
        id,
        kind: AgentKind::Rover,
        position: at,
        speed: 1.0,
        energy: 10_000.0,
        energy_per_meter: 1.0,
        competences: vec!["TAKING_PICTURE".into()],
        life_support: true,
    }
}

async fn connect(
    addr: SocketAddr,
    id: &str,
    kind: protocol::AgentKind,
    at: [f32; 2],
) -> anyhow::Result<AgentConn> {
    let s = TcpStream::connect(addr).await?;
    s.set_nodelay(true)?;
    let name = protocol::name(id).ok_or_else(|| anyhow::anyhow!("bad id"))?;
    let mut c = Connection::open(s, name.clone(), protocol::Framing::Binary, None);
    c.say_hello(&protocol::Hello {
        name,
        kind,
        competences: Default::default(),
        protocol_version: protocol::PROTOCOL_VERSION,
        nonce: None,
    })
    .await?;
    c.write_message(&update(at, None)).await?;
    Ok(c)
}

fn update(at: [f32; 2], help: Option<HelpType>) -> ToExecutive {
    ToExecutive::Update(Update {
        x: at[0],
        y: at[1],
        heading: 0.0,
        speed: 0.0,
        energy: 1000.0,
        astronaut: help.map(|h| AstronautStatus {
            disabled: false,
            require_help: true,
            help: Some(h),
        }),
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Emergency, then cancellation, `trials` times: the time from writing the help
/// update to reading the rescuer's Goto on its socket.
async fn help_latency(trials: usize) -> anyhow::Result<()> {
    let mut scenario = Scenario {
        name: "help-bench".into(),
        seed: None,
        agents: Vec::new(),
        tasks: Vec::new(),
        state: Default::default(),
    };
    scenario.agents.push(AgentSpec {
        kind: AgentKind::Astronaut,
        ..rover("astronaut0".into(), [0.0, 0.0])
    });
    for i in 0..3 {
        scenario
            .agents
            .push(rover(format!("rover{i}"), [10.0 * (i + 1) as f64, 0.0]));
    }
    // Far-away work the rovers never reach (they never report arriving), so the
    // mission stays open for every trial.
    let mut far = crowd(3).tasks;
    for t in &mut far {
        t.position[0] += 500.0;
    }
    scenario.tasks = far;
    let mut mission = Mission::loopback(scenario, 1.0);
    mission.planner.replan_s = 0.02;
    mission.planner.emergency_s = 0.02;
    mission.monitor.agent_timeout_s = 600.0;
    let listener = TcpListener::bind(("127.0.0.1", 0)).await?;
    let addr = listener.local_addr()?;
    let (obs_tx, mut obs_rx) = mpsc::unbounded_channel();
    let m = mission.clone();
    tokio::spawn(async move {
        let _ = run_mission(
            &m,
            listener,
            MissionLog::disabled(),
            std::future::pending(),
            |o| {
                let _ = obs_tx.send(o);
            },
        )
        .await;
    });
    let obs = obs_rx
        .recv()
        .await
        .ok_or_else(|| anyhow::anyhow!("mission did not start"))?;
    let mut events = obs.events.subscribe();
    if std::env::var_os("BENCH_TRACE").is_some() {
        let mut all = obs.events.subscribe();
        tokio::spawn(async move {
            while let Ok(e) = all.recv().await {
                eprintln!("{}", basestation::demo::render(&e));
            }
        });
    }
    let (goto_tx, mut goto_rx) = mpsc::unbounded_channel();
    for i in 0..3 {
        let mut c = connect(
            addr,
            &format!("rover{i}"),
            protocol::AgentKind::Rover,
            [10.0 * (i + 1) as f32, 0.0],
        )
        .await?;
        let tx = goto_tx.clone();
        tokio::spawn(async move {
            while let Ok(Some(m)) = c.read_message().await {
                if let ToAgent::Goto { x, y } = m.message
                    && x == 1.0
                    && y == 1.0
                {
                    let _ = tx.send(Instant::now());
                }
            }
        });
    }
    let mut astronaut = connect(
        addr,
        "astronaut0",
        protocol::AgentKind::Astronaut,
        [1.0, 1.0],
    )
    .await?;
    let mut samples = Vec::with_capacity(trials);
    for _ in 0..trials {
        // Gotos from the previous trial's re-plans are not this trial's answer.
        while goto_rx.try_recv().is_ok() {}
        let t0 = Instant::now();
        astronaut
            .write_message(&update([1.0, 1.0], Some(HelpType::Emergency)))
            .await?;
        let t1 = tokio::time::timeout(Duration::from_secs(5), goto_rx.recv())
            .await?
            .ok_or_else(|| anyhow::anyhow!("no rescuer goto"))?;
        samples.push(t1.duration_since(t0).as_secs_f64() * 1e3);
        let cancel = ToExecutive::Update(Update {
            x: 1.0,
            y: 1.0,
            heading: 0.0,
            speed: 0.0,
            energy: 1000.0,
            astronaut: Some(AstronautStatus {
                disabled: false,
                require_help: false,
                help: None,
            }),
        });
        astronaut.write_message(&cancel).await?;
        // The cancellation's re-plan must be applied before the next trial.
        loop {
            let e = tokio::time::timeout(Duration::from_secs(5), events.recv()).await??;
            if matches!(
                e.event,
                ExecEvent::PlanApplied {
                    reason: ReplanReason::HelpCancelled,
                    ..
                }
            ) {
                break;
            }
        }
        // Drain anything the astronaut was sent, so its socket never fills.
        while let Ok(Ok(Some(_))) =
            tokio::time::timeout(Duration::from_millis(1), astronaut.read_message()).await
        {}
    }
    samples.sort_by(f64::total_cmp);
    println!(
        "help message -> rescuer's new goto over loopback TCP ({trials} trials): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        percentile(&samples, 0.5),
        percentile(&samples, 0.99),
        samples[samples.len() - 1]
    );
    Ok(())
}

/// Planned duration of every task of the crowd, s; the agents take exactly this long.
const TASK_S: f64 = 4.0;

fn crowd(n: usize) -> Scenario {
    let mut s = Scenario {
        name: format!("crowd-{n}"),
        seed: None,
        agents: Vec::new(),
        tasks: Vec::new(),
        state: Default::default(),
    };
    for i in 0..n {
        s.agents.push(rover(
            format!("r{i}"),
            [(i % 10) as f64 * 5.0, (i / 10) as f64 * 5.0],
        ));
    }
    // Two tasks per agent on a grid among the agents, so every agent has a chain of
    // steps and the dispatcher keeps working through the measurement.
    let side = (2 * n).isqrt().max(1);
    for k in 0..2 * n {
        s.tasks.push(TaskSpec {
            id: format!("t{k}"),
            kind: "TAKE_PICTURE".into(),
            position: [(k % side) as f64 * 2.5 + 1.0, (k / side) as f64 * 2.5 + 1.0],
            competences: vec!["TAKING_PICTURE".into()],
            duration: TASK_S,
            energy: 1.0,
            after: Vec::new(),
            approval: false,
            value: 1.0,
        });
    }
    s
}

/// The executive side: plans, dispatches and monitors `n` agents run by a child
/// process; prints its own CPU use and the child's dispatch latencies.
async fn many_agents(
    n: usize,
    seconds: f64,
    log_path: Option<std::path::PathBuf>,
) -> anyhow::Result<()> {
    // With a log, every message in and out is written as in a real mission, and the
    // writer thread's CPU is counted with the rest.
    let (log, _writer) = match &log_path {
        Some(p) => {
            let (l, w) = MissionLog::create(p)?;
            (l, Some(w))
        }
        None => (MissionLog::disabled(), None),
    };
    let mut mission = Mission::loopback(crowd(n), 1.0);
    mission.planner.initial_s = 1.0;
    mission.monitor.agent_timeout_s = 10.0;
    let listener = TcpListener::bind(("127.0.0.1", 0)).await?;
    let addr = listener.local_addr()?;
    let mut child = tokio::process::Command::new(std::env::current_exe()?)
        .args([
            "--clients",
            &addr.to_string(),
            "--agents",
            &n.to_string(),
            "--seconds",
            // The agents outlive the measurement: the team connects and is planned first.
            &(seconds + 20.0).to_string(),
        ])
        .spawn()?;
    let (obs_tx, mut obs_rx) = mpsc::unbounded_channel();
    let m = mission.clone();
    let exec = tokio::spawn(async move {
        run_mission(
            &m,
            listener,
            log,
            tokio::time::sleep(Duration::from_secs_f64(seconds + 30.0)),
            |o| {
                let _ = obs_tx.send(o);
            },
        )
        .await
    });
    let obs = obs_rx
        .recv()
        .await
        .ok_or_else(|| anyhow::anyhow!("mission did not start"))?;
    let mut events = obs.events.subscribe();
    // CPU is counted from the moment the team is complete and planned.
    loop {
        let e = events.recv().await?;
        match e.event {
            ExecEvent::PlanApplied {
                tasks, planning_ms, ..
            } => {
                println!("{n} agents: initial plan of {tasks} tasks in {planning_ms:.0} ms");
                break;
            }
            ExecEvent::PlanFailed { error } => {
                println!(
                    "{n} agents: the planner refused the team ({error}); measuring the link and monitor only"
                );
                break;
            }
            _ => {}
        }
    }
    let (cpu0, t0) = (process_cpu_s(), Instant::now());
    tokio::time::sleep(Duration::from_secs_f64(seconds)).await;
    let (cpu1, wall) = (process_cpu_s(), t0.elapsed().as_secs_f64());
    let status = child.wait().await?;
    let logged = match &log_path {
        Some(p) => format!(
            ", mission log on ({:.1} MB written)",
            std::fs::metadata(p).map_or(0, |m| m.len()) as f64 / 1e6
        ),
        None => ", mission log off".into(),
    };
    println!(
        "executive + link server CPU with {n} agents updating at 30 Hz: {:.1} % of one core over {wall:.1} s{logged}",
        (cpu1 - cpu0) / wall * 100.0
    );
    exec.abort();
    anyhow::ensure!(status.success(), "the agents' process failed");
    Ok(())
}

/// Seconds of CPU this process has used (user + system), from /proc.
fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // Fields 14 and 15 of stat (utime, stime), counted after the command name.
    (ticks(11) + ticks(12)) / 100.0
}

/// The agents' side: `n` connections, each updating at 30 Hz, reporting arrival at
/// once on a Goto and completion [`TASK_S`] after an Execute; measures each report ->
/// the agent's next command.
async fn clients(addr: SocketAddr, n: usize, seconds: f64) -> anyhow::Result<()> {
    let (lat_tx, mut lat_rx) = mpsc::unbounded_channel::<f64>();
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut tasks = Vec::new();
    for i in 0..n {
        let at = [(i % 10) as f32 * 5.0, (i / 10) as f32 * 5.0];
        let mut c = connect(addr, &format!("r{i}"), protocol::AgentKind::Rover, at).await?;
        let tx = lat_tx.clone();
        tasks.push(tokio::spawn(async move {
            let mut pos = at;
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / 30.0));
            let mut replied: Option<Instant> = None;
            // The task under way and when it ends.
            let mut working: Option<(u32, tokio::time::Instant)> = None;
            while Instant::now() < end {
                let finish = async {
                    match working {
                        Some((_, at)) => tokio::time::sleep_until(at).await,
                        None => std::future::pending().await,
                    }
                };
                tokio::select! {
                    got = c.read_message() => {
                        let Ok(Some(m)) = got else { break };
                        if !matches!(m.message, ToAgent::Goto { .. } | ToAgent::Execute { .. }) {
                            continue;
                        }
                        if let Some(t) = replied.take() {
                            let _ = tx.send(t.elapsed().as_secs_f64() * 1e3);
                        }
                        match m.message {
                            ToAgent::Goto { x, y } => {
                                pos = [x, y];
                                if c.write_message(&ToExecutive::Arrived { x, y }).await.is_err() { break; }
                                replied = Some(Instant::now());
                            }
                            ToAgent::Execute { task, .. } => {
                                let ends = tokio::time::Instant::now() + Duration::from_secs_f64(TASK_S);
                                working = Some((task, ends));
                            }
                            _ => {}
                        }
                    }
                    _ = finish => {
                        let Some((task, _)) = working.take() else { continue };
                        let done = ToExecutive::TaskCompletion {
                            task_type: protocol::name("TAKE_PICTURE").unwrap_or_default(),
                            task,
                            outcome: protocol::Outcome::Success,
                        };
                        if c.write_message(&done).await.is_err() { break; }
                        replied = Some(Instant::now());
                    }
                    _ = tick.tick() => {
                        if c.write_message(&update(pos, None)).await.is_err() { break; }
                    }
                }
            }
        }));
    }
    drop(lat_tx);
    for t in tasks {
        let _ = t.await;
    }
    let mut samples = Vec::new();
    while let Some(s) = lat_rx.recv().await {
        samples.push(s);
    }
    samples.sort_by(f64::total_cmp);
    if samples.is_empty() {
        println!("dispatch latency: no commands followed a report (nothing was dispatched)");
    } else {
        println!(
            "dispatch latency (agent's report -> its next command, {} samples): p50 {:.3} ms, p99 {:.3} ms",
            samples.len(),
            percentile(&samples, 0.5),
            percentile(&samples, 0.99)
        );
    }
    Ok(())
}

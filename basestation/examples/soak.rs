//! Soak benchmark: half an hour of mission time (sped up 20x, about 90 s of wall time)
//! of back-to-back missions with 20 simulated agents, under faults:
//!
//! - every TCP agent goes through a proxy that cuts a random live link every ~2 s;
//! - an agent is killed every ~4 s (its task aborted, its sockets closed) and
//!   restarted 1 to 3 s later, as a rover that reboots;
//! - one agent flies on a serial radio (a pty pair) whose bytes are corrupted both
//!   ways, about one in 500;
//! - a client spews garbage at the agents' TCP port, ~50 connections a second.
//!
//! It reports missions completed, tasks done against planned, re-plans, the process's
//! peak RSS and open file descriptors at the start and after each mission (the
//! agents run in this process too, but are all stopped when those are counted),
//! the mission log's size, and every panic or hang.
//!
//! `cargo run --release -p basestation --example soak [-- --mission-minutes 30
//! --speedup 20 --seed 1]`

use std::io;
use std::net::SocketAddr;
use std::os::fd::OwnedFd;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, ready};
use std::time::{Duration, Instant};

use basestation::executive::{ExecEvent, MissionSummary, run_mission};
use basestation::mission::{Mission, TransportKind};
use basestation::mission_log::MissionLog;
use basestation::planner::builtin::{GeneratorConfig, generate};
use basestation::planner::scenario::{AgentSpec, Scenario};
use basestation::sim_agent;
use basestation::sim_agent::pty::PtyMaster;
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// Agents per mission: the thesis's team of four, five times over.
const TEAMS: usize = 5;
/// Tasks per mission.
const TASKS: usize = 40;
/// The agent on the serial radio.
const RADIO_AGENT: &str = "rover1-4";
/// Chance that a byte on the radio is corrupted, each way.
const RADIO_CORRUPTION: f64 = 0.002;
/// Wall time one mission may take before it counts as hung.
const MISSION_WALL_LIMIT: Duration = Duration::from_secs(60);
/// Mean wall time between link cuts, agent kills and garbage connections.
const CUT_EVERY: Duration = Duration::from_secs(2);
const KILL_EVERY: Duration = Duration::from_secs(4);
const GARBAGE_EVERY: Duration = Duration::from_millis(20);

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let get = |flag: &str, default: f64| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let mission_s = get("--mission-minutes", 30.0) * 60.0;
    let speedup = get("--speedup", 20.0);
    let seed = get("--seed", 1.0) as u64;

    let panics = Arc::new(AtomicU64::new(0));
    let counted = Arc::clone(&panics);
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        counted.fetch_add(1, Ordering::Relaxed);
        default_hook(info);
    }));

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let radio = Radio::open()?;
    let start = Usage::now();
    println!(
        "soak: {:.0} mission s at {speedup}x ({:.0} s wall), {} agents, {TASKS} tasks a mission, seed {seed}",
        mission_s,
        mission_s / speedup,
        TEAMS * 4
    );
    println!("start: {start}; load average {}", load_average());
    let wall_budget = Duration::from_secs_f64(mission_s / speedup);
    let began = Instant::now();
    let mut totals = Totals::default();
    let mut n = 0u64;
    // The first mission warms up the allocator and the planner; growth is judged
    // from its end to the last one's.
    let mut settled = None;
    while began.elapsed() < wall_budget {
        n += 1;
        let result = rt.block_on(one_mission(n, seed + n, speedup, &radio));
        let after = Usage::now();
        settled.get_or_insert(after);
        match &result {
            Ok(m) => println!(
                "mission {n}: {} in {:.1} s wall, {:.0} mission s: {}/{} tasks, {} re-plans, {} abandoned; {} cuts, {} kills, {} garbage connections, log {} kB; {after}",
                if m.completed { "completed" } else { "HUNG" },
                m.wall.as_secs_f64(),
                m.summary.actual_makespan_s,
                m.summary.tasks_done,
                m.summary.tasks_total,
                m.summary.replans,
                m.summary.abandoned.len(),
                m.faults.cuts,
                m.faults.kills,
                m.faults.garbage,
                m.log_bytes / 1000,
            ),
            Err(e) => println!("mission {n}: failed: {e}; {after}"),
        }
        totals.add(result);
    }
    let end = Usage::now();
    drop(rt);
    let settled = settled.unwrap_or(start);
    println!("---");
    println!(
        "missions completed: {} of {} ({} hung, {} failed)",
        totals.completed, n, totals.hung, totals.failed
    );
    println!(
        "tasks done: {} of {} planned; re-plans: {}; abandoned: {}",
        totals.done, totals.total, totals.replans, totals.abandoned
    );
    println!(
        "faults: {} link cuts, {} agent kills, {} garbage connections; radio bytes corrupted {} of {}",
        totals.cuts,
        totals.kills,
        totals.garbage,
        radio.corrupted.load(Ordering::Relaxed),
        radio.passed.load(Ordering::Relaxed)
    );
    println!(
        "mission log: largest {} kB, {} refusal records in all",
        totals.largest_log / 1000,
        totals.refusal_events
    );
    println!("start:                {start}");
    println!("after first mission:  {settled}");
    println!("after last mission:   {end}");
    println!(
        "growth since the first mission: {} fds, {} kB RSS",
        end.fds as i64 - settled.fds as i64,
        end.rss_kb as i64 - settled.rss_kb as i64
    );
    println!("panics: {}", panics.load(Ordering::Relaxed));
    println!(
        "wall: {:.1} s; load average {}",
        began.elapsed().as_secs_f64(),
        load_average()
    );
    Ok(())
}

/// What one mission gave.
struct MissionResult {
    summary: MissionSummary,
    completed: bool,
    wall: Duration,
    faults: FaultCounts,
    log_bytes: u64,
    refusal_events: u64,
}

#[derive(Default)]
struct Totals {
    completed: u64,
    hung: u64,
    failed: u64,
    done: usize,
    total: usize,
    replans: usize,
    abandoned: usize,
    cuts: u64,
    kills: u64,
    garbage: u64,
    largest_log: u64,
    refusal_events: u64,
}

impl Totals {
    fn add(&mut self, r: anyhow::Result<MissionResult>) {
        let Ok(m) = r else {
            self.failed += 1;
            return;
        };
        if m.completed {
            self.completed += 1;
        } else {
            self.hung += 1;
        }
        self.done += m.summary.tasks_done;
        self.total += m.summary.tasks_total;
        self.replans += m.summary.replans;
        self.abandoned += m.summary.abandoned.len();
        self.cuts += m.faults.cuts;
        self.kills += m.faults.kills;
        self.garbage += m.faults.garbage;
        self.largest_log = self.largest_log.max(m.log_bytes);
        self.refusal_events += m.refusal_events;
    }
}

#[derive(Default, Clone, Copy)]
struct FaultCounts {
    cuts: u64,
    kills: u64,
    garbage: u64,
}

/// The thesis's kind of random case with its team five times over.
fn scenario(seed: u64) -> Scenario {
    let mut s = generate(&GeneratorConfig::thesis_kind("soak", TASKS, seed));
    let team = s.agents.clone();
    s.agents = (0..TEAMS)
        .flat_map(|k| {
            team.iter().map(move |a| AgentSpec {
                id: format!("{}-{k}", a.id),
                position: [a.position[0] + k as f64, a.position[1] - k as f64],
                energy: 5_000.0,
                ..a.clone()
            })
        })
        .collect();
    s.name = format!("soak-{seed}");
    s
}

async fn one_mission(
    n: u64,
    seed: u64,
    speedup: f64,
    radio: &Radio,
) -> anyhow::Result<MissionResult> {
    let mut mission = Mission::loopback(scenario(seed), speedup);
    mission.planner.initial_s = 1.0;
    mission.planner.replan_s = 1.0;
    mission.planner.seed = seed;
    mission.sim.seed = seed;
    mission.sim.failure_probability = 0.05;
    mission.sim.emergency_rate_per_hour = 2.0;
    mission.sim.tool_help_rate_per_hour = 2.0;
    let link = mission
        .agents
        .iter_mut()
        .find(|a| a.id == RADIO_AGENT)
        .ok_or_else(|| anyhow::anyhow!("{RADIO_AGENT} is not in the scenario"))?;
    link.transport = TransportKind::Serial;
    link.device = Some(radio.path.clone());

    let log_path = std::env::temp_dir().join(format!("soak-{}-{n}.mcap", std::process::id()));
    let (log, writer) = MissionLog::create(&log_path)?;
    let base = TcpListener::bind(("127.0.0.1", 0)).await?;
    let base_addr = base.local_addr()?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let faults = Arc::new(Mutex::new(FaultCounts::default()));

    let proxy = Proxy::start(base_addr, stop_rx.clone()).await?;
    let tasks: Vec<JoinHandle<()>> = vec![
        tokio::spawn(
            proxy
                .clone()
                .cut_links(seed, Arc::clone(&faults), stop_rx.clone()),
        ),
        tokio::spawn(agents(
            mission.clone(),
            proxy.addr,
            seed,
            Arc::clone(&faults),
            stop_rx.clone(),
        )),
        tokio::spawn(radio_agent(
            mission.clone(),
            radio.stream()?,
            stop_rx.clone(),
        )),
        tokio::spawn(garbage(
            base_addr,
            seed,
            Arc::clone(&faults),
            stop_rx.clone(),
        )),
    ];

    let started = Instant::now();
    let hung = Arc::new(AtomicBool::new(false));
    let timed_out = Arc::clone(&hung);
    let events = Arc::new(AtomicU64::new(0));
    let refusals = Arc::clone(&events);
    let watched = Arc::new(Mutex::new(None));
    let snapshot = Arc::clone(&watched);
    let summary = run_mission(
        &mission,
        base,
        log.clone(),
        async move {
            tokio::time::sleep(MISSION_WALL_LIMIT).await;
            timed_out.store(true, Ordering::Relaxed);
        },
        |obs| {
            *lock(&snapshot) = Some(obs.snapshot.clone());
            let mut rx = obs.events.subscribe();
            tokio::spawn(async move {
                loop {
                    match rx.recv().await {
                        Ok(e) if matches!(e.event, ExecEvent::LinkRefused { .. }) => {
                            refusals.fetch_add(1, Ordering::Relaxed);
                        }
                        Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                        Err(_) => break,
                    }
                }
            });
        },
    )
    .await?;
    let wall = started.elapsed();
    if hung.load(Ordering::Relaxed)
        && let Some(snapshot) = lock(&watched).as_ref()
    {
        explain_hang(&snapshot.borrow());
    }
    let _ = stop_tx.send(true);
    for t in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(10), t).await;
    }
    drop(log);
    writer.finish()?;
    let log_bytes = std::fs::metadata(&log_path).map_or(0, |m| m.len());
    let _ = std::fs::remove_file(&log_path);
    // Let closed sockets and finished tasks go before the descriptors are counted.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let faults = *faults.lock().unwrap_or_else(|p| p.into_inner());
    Ok(MissionResult {
        summary,
        completed: !hung.load(Ordering::Relaxed),
        wall,
        faults,
        log_bytes,
        refusal_events: events.load(Ordering::Relaxed),
    })
}

/// What keeps a mission open that should have ended: agents with a step under way or
/// queued, and the last events.
fn explain_hang(s: &basestation::executive::Snapshot) {
    println!(
        "  not finished at {:.0} mission s (planning: {})",
        s.mission_s, s.planning
    );
    for a in s
        .agents
        .iter()
        .filter(|a| a.current.is_some() || !a.queue.is_empty())
    {
        println!(
            "  {}: link {:?}, current {:?}, {} queued, help {:?}, left {}",
            a.id,
            a.link,
            a.current,
            a.queue.len(),
            a.help,
            a.left
        );
    }
    for e in s.events.iter().rev().take(12).rev() {
        println!(
            "  [{:.1}] {}",
            e.t_s,
            serde_json::to_string(&e.event).unwrap_or_default()
        );
    }
}

/// Runs every TCP agent, killing one at random every ~[`KILL_EVERY`] and restarting
/// it 1 to 3 s later.
async fn agents(
    mission: Mission,
    addr: SocketAddr,
    seed: u64,
    faults: Arc<Mutex<FaultCounts>>,
    mut stop: watch::Receiver<bool>,
) {
    let ids: Vec<String> = mission
        .agents
        .iter()
        .filter(|a| a.transport == TransportKind::Tcp)
        .map(|a| a.id.clone())
        .collect();
    let stopper = stop.clone();
    let start = |id: &str| {
        let (m, id, mut stop) = (mission.clone(), id.to_string(), stopper.clone());
        tokio::spawn(async move {
            let _ = sim_agent::run(&m, &id, addr, async move {
                let _ = stop.wait_for(|s| *s).await;
            })
            .await;
        })
    };
    let mut running: Vec<JoinHandle<()>> = ids.iter().map(|id| start(id)).collect();
    let mut rng = StdRng::seed_from_u64(seed ^ 0x4b11);
    loop {
        let pause = KILL_EVERY.mul_f64(rng.random_range(0.5..1.5));
        tokio::select! {
            _ = stop.wait_for(|s| *s) => break,
            () = tokio::time::sleep(pause) => {}
        }
        let victim = rng.random_range(0..ids.len());
        running[victim].abort();
        lock(&faults).kills += 1;
        let down = Duration::from_secs_f64(rng.random_range(1.0..3.0));
        tokio::select! {
            _ = stop.wait_for(|s| *s) => break,
            () = tokio::time::sleep(down) => {}
        }
        running[victim] = start(&ids[victim]);
    }
    for r in running {
        let _ = r.await;
    }
}

/// The agent on the radio, over the corrupting far end, until the mission is over.
async fn radio_agent(
    mission: Mission,
    stream: Corrupting<PtyMaster>,
    mut stop: watch::Receiver<bool>,
) {
    let _ = sim_agent::run_on(&mission, RADIO_AGENT, stream, async move {
        let _ = stop.wait_for(|s| *s).await;
    })
    .await;
}

/// Connects to the agents' port ~every [`GARBAGE_EVERY`] and sends random bytes.
async fn garbage(
    addr: SocketAddr,
    seed: u64,
    faults: Arc<Mutex<FaultCounts>>,
    mut stop: watch::Receiver<bool>,
) {
    let mut rng = StdRng::seed_from_u64(seed ^ 0x6a7b);
    loop {
        tokio::select! {
            _ = stop.wait_for(|s| *s) => return,
            () = tokio::time::sleep(GARBAGE_EVERY) => {}
        }
        let Ok(mut s) = TcpStream::connect(addr).await else {
            continue;
        };
        let len = rng.random_range(1..600);
        let bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        let _ = s.write_all(&bytes).await;
        lock(&faults).garbage += 1;
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A TCP proxy in front of the base station whose links can be cut.
#[derive(Clone)]
struct Proxy {
    addr: SocketAddr,
    live: Arc<Mutex<Vec<JoinHandle<()>>>>,
}

impl Proxy {
    async fn start(to: SocketAddr, mut stop: watch::Receiver<bool>) -> io::Result<Self> {
        let listener = TcpListener::bind(("127.0.0.1", 0)).await?;
        let proxy = Self {
            addr: listener.local_addr()?,
            live: Arc::default(),
        };
        let live = Arc::clone(&proxy.live);
        tokio::spawn(async move {
            loop {
                let accepted = tokio::select! {
                    _ = stop.wait_for(|s| *s) => break,
                    a = listener.accept() => a,
                };
                let Ok((mut agent, _)) = accepted else {
                    continue;
                };
                let pipe = tokio::spawn(async move {
                    if let Ok(mut base) = TcpStream::connect(to).await {
                        let _ = agent.set_nodelay(true);
                        let _ = base.set_nodelay(true);
                        let _ = tokio::io::copy_bidirectional(&mut agent, &mut base).await;
                    }
                });
                let mut live = lock(&live);
                live.retain(|p| !p.is_finished());
                live.push(pipe);
            }
            for p in lock(&live).drain(..) {
                p.abort();
            }
        });
        Ok(proxy)
    }

    /// Cuts a random live link every ~[`CUT_EVERY`].
    async fn cut_links(
        self,
        seed: u64,
        faults: Arc<Mutex<FaultCounts>>,
        mut stop: watch::Receiver<bool>,
    ) {
        let mut rng = StdRng::seed_from_u64(seed ^ 0xc075);
        loop {
            let pause = CUT_EVERY.mul_f64(rng.random_range(0.5..1.5));
            tokio::select! {
                _ = stop.wait_for(|s| *s) => return,
                () = tokio::time::sleep(pause) => {}
            }
            let mut live = lock(&self.live);
            live.retain(|p| !p.is_finished());
            if !live.is_empty() {
                let i = rng.random_range(0..live.len());
                live.swap_remove(i).abort();
                lock(&faults).cuts += 1;
            }
        }
    }
}

/// A pty pair standing in for a radio modem pair: the base station opens the slave's
/// path; the agent speaks on the master, through [`Corrupting`].
struct Radio {
    path: std::path::PathBuf,
    master: OwnedFd,
    /// Held so the master never reads EIO between two missions.
    _slave: OwnedFd,
    corrupted: Arc<AtomicU64>,
    passed: Arc<AtomicU64>,
}

impl Radio {
    fn open() -> anyhow::Result<Self> {
        let pty = nix::pty::openpty(None, None)?;
        let mut raw = tcgetattr(&pty.slave)?;
        cfmakeraw(&mut raw);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &raw)?;
        Ok(Self {
            path: nix::unistd::ttyname(&pty.slave)?,
            master: pty.master,
            _slave: pty.slave,
            corrupted: Arc::default(),
            passed: Arc::default(),
        })
    }

    /// The master side for one mission (a duplicate of the descriptor).
    fn stream(&self) -> io::Result<Corrupting<PtyMaster>> {
        Ok(Corrupting {
            inner: PtyMaster::new(self.master.try_clone()?)?,
            rng: StdRng::seed_from_u64(self.passed.load(Ordering::Relaxed)),
            corrupted: Arc::clone(&self.corrupted),
            passed: Arc::clone(&self.passed),
        })
    }
}

/// A byte stream that corrupts about one byte in 1/[`RADIO_CORRUPTION`] each way.
struct Corrupting<S> {
    inner: S,
    rng: StdRng,
    corrupted: Arc<AtomicU64>,
    passed: Arc<AtomicU64>,
}

impl<S> Corrupting<S> {
    fn corrupt(&mut self, bytes: &mut [u8]) {
        for b in bytes.iter_mut() {
            if self.rng.random_bool(RADIO_CORRUPTION) {
                *b ^= self.rng.random_range(1..=255u8);
                self.corrupted.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.passed.fetch_add(bytes.len() as u64, Ordering::Relaxed);
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Corrupting<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        ready!(Pin::new(&mut self.inner).poll_read(cx, buf))?;
        let mut got = buf.filled()[before..].to_vec();
        self.corrupt(&mut got);
        buf.filled_mut()[before..].copy_from_slice(&got);
        Poll::Ready(Ok(()))
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Corrupting<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let mut out = buf.to_vec();
        // The same draw for a retried write would be nicer; a retry after Pending
        // corrupts afresh, which a radio may do too.
        self.corrupt(&mut out);
        Pin::new(&mut self.inner).poll_write(cx, &out)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Resident and peak memory and open descriptors of this process.
#[derive(Debug, Clone, Copy)]
struct Usage {
    rss_kb: u64,
    peak_rss_kb: u64,
    fds: usize,
}

impl Usage {
    fn now() -> Self {
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let field = |name: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        Self {
            rss_kb: field("VmRSS:"),
            peak_rss_kb: field("VmHWM:"),
            fds: std::fs::read_dir("/proc/self/fd").map_or(0, |d| d.count()),
        }
    }
}

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "RSS {} kB (peak {} kB), {} open fds",
            self.rss_kb, self.peak_rss_kb, self.fds
        )
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

//! `basestation run`, `sim-agent` and `demo`: the commands that fly a mission, each on
//! its own async runtime.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use basestation::mission::Mission;
use basestation::mission_log::MissionLog;
use basestation::{demo, executive, sim_agent};
use tokio::sync::broadcast::error::RecvError;

/// The arguments of `demo`.
#[derive(clap::Args)]
pub(super) struct DemoArgs {
    /// Built-in scenario name or scenario file; its first rover runs on the real
    /// stack unless --sim-only [default: lab-demo, with --sim-only thesis-base].
    #[arg(long)]
    scenario: Option<String>,
    /// Simulate every agent, with a sped-up mission clock (no hal-sim, no rover-fw).
    #[arg(long)]
    sim_only: bool,
    /// Seed of the simulated agents and the planner.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mission clock speed-up of every simulated agent, with --sim-only [default: 1
    /// with the web UI, else 10]; a real rover runs at 1.
    #[arg(long)]
    speedup: Option<f64>,
    /// Mission time of the astronaut's emergency in seconds, or `none`.
    #[arg(long, default_value = "20", value_parser = emergency_at, allow_negative_numbers = true)]
    emergency_at: EmergencyAt,
    /// Write the mission log (MCAP) here.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Print only the summary, its last line one JSON object.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    ui: basestation::ui::UiArgs,
}

/// `--emergency-at`: a mission time in seconds, or none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct EmergencyAt(Option<f64>);

/// Parses `--emergency-at`: `none`, or a finite number of seconds from 0; the upper
/// bound depends on the demo's pace and is checked by [`demo`].
fn emergency_at(arg: &str) -> Result<EmergencyAt, String> {
    if arg.trim().eq_ignore_ascii_case("none") {
        return Ok(EmergencyAt(None));
    }
    match arg.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && s >= 0.0 => Ok(EmergencyAt(Some(s))),
        _ => Err(format!(
            "must be a mission time in seconds from 0, or `none` for no emergency, not {arg:?}"
        )),
    }
}

/// A multi-threaded runtime with timers and I/O.
fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Logs to stderr, filtered by `RUST_LOG` (default `info`).
fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Completes on Ctrl-C (SIGINT) or SIGTERM, which `timeout`, `kill` and systemd send,
/// so each ends a mission the same clean way: summary logged, log footer written.
/// The handlers are installed at the call (inside the runtime), not when the future
/// is first polled, so a signal that comes before then is not lost to the default
/// action, which would kill the process.
pub(super) fn interrupted() -> impl std::future::Future<Output = ()> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let watch = |kind: SignalKind, name: &str| {
            signal(kind)
                .inspect_err(|e| tracing::warn!("cannot watch for {name}: {e}"))
                .ok()
        };
        let mut int = watch(SignalKind::interrupt(), "SIGINT");
        let mut term = watch(SignalKind::terminate(), "SIGTERM");
        async move {
            async fn next(s: &mut Option<tokio::signal::unix::Signal>) {
                match s {
                    Some(s) => {
                        s.recv().await;
                    }
                    None => std::future::pending::<()>().await,
                }
            }
            tokio::select! {
                () = next(&mut int) => {}
                () = next(&mut term) => {}
            }
        }
    }
    #[cfg(not(unix))]
    async {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// `run --mission FILE`: serves the mission until it ends, Ctrl-C or SIGTERM.
pub(super) fn run_mission(path: &Path, ui: &basestation::ui::UiArgs) -> anyhow::Result<()> {
    init_tracing();
    let mission = Mission::load(path)?;
    runtime()?.block_on(async {
        let ui = super::web_ui::RunUi::bind(&mission, ui).await?;
        let listener = tokio::net::TcpListener::bind(mission.listen)
            .await
            .with_context(|| format!("cannot listen for agents on {}", mission.listen))?;
        let (log, writer) = match &mission.log {
            Some(p) => {
                let (l, w) = MissionLog::create(p)?;
                (l, Some(w))
            }
            None => (MissionLog::disabled(), None),
        };
        let stopped = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = std::sync::Arc::clone(&stopped);
        let signal = interrupted();
        let shutdown = async move {
            signal.await;
            flag.store(true, std::sync::atomic::Ordering::SeqCst);
        };
        // With port 0 the system picks the port: tell the one agents must use.
        let bound = listener
            .local_addr()
            .with_context(|| format!("cannot read the address bound for {}", mission.listen))?;
        tracing::info!("listening for agents on {bound}");
        let ui_addr = ui.as_ref().map(super::web_ui::RunUi::addr);
        let summary = executive::run_mission(&mission, listener, log, shutdown, |obs| {
            if let Some(ui) = ui {
                ui.serve(obs.clone());
            }
            let mut rx = obs.events.subscribe();
            tokio::spawn(async move {
                loop {
                    match rx.recv().await {
                        Ok(e) => println!("{}", demo::render(&e)),
                        // A slow terminal misses some lines, never the rest of them.
                        Err(RecvError::Lagged(n)) => {
                            tracing::warn!("{n} events not shown (the terminal fell behind)")
                        }
                        Err(RecvError::Closed) => break,
                    }
                }
            });
        })
        .await?;
        for line in demo::summary_lines(&summary) {
            println!("{line}");
        }
        if let Some(w) = writer {
            w.finish()?;
        }
        if let Some(addr) = ui_addr.filter(|_| !stopped.load(std::sync::atomic::Ordering::SeqCst)) {
            super::web_ui::hold(addr).await;
        }
        Ok(())
    })
}

/// `sim-agent --mission FILE --agent ID`: one simulated agent until Ctrl-C or SIGTERM.
pub(super) fn sim_agent(
    path: &Path,
    agent: &str,
    connect: Option<std::net::SocketAddr>,
) -> anyhow::Result<()> {
    init_tracing();
    let mission = Mission::load(path)?;
    let addr = connect.unwrap_or(mission.listen);
    runtime()?.block_on(async {
        let stop = interrupted();
        tracing::info!("{agent}: connecting to {addr}");
        let exit = sim_agent::run(&mission, agent, addr, stop).await?;
        tracing::info!("{agent}: {exit:?}");
        Ok(())
    })
}

/// `demo`: a whole mission, one rover on the real stack beside simulated agents (or
/// all simulated with --sim-only), then its summary.
pub(super) fn demo(args: &DemoArgs) -> anyhow::Result<()> {
    // The web UI is on unless --json or --ui off; --json keeps it only when asked for.
    let ui = args.ui.resolve(None, !args.json);
    let watched = ui.is_some() && !args.json;
    let real_rover = !args.sim_only;
    if real_rover && args.speedup.is_some_and(|s| s != 1.0) {
        bail!("--speedup needs --sim-only: a rover on the real stack runs at 1x");
    }
    let default_scenario = if real_rover {
        "lab-demo"
    } else {
        "thesis-base"
    };
    let opts = demo::DemoOptions {
        scenario: args
            .scenario
            .clone()
            .unwrap_or_else(|| default_scenario.to_owned()),
        seed: args.seed,
        real_rover,
        // A person watching sees the mission at its own pace; hal-sim runs in real
        // time, so a real rover's mission does too.
        speedup: args
            .speedup
            .unwrap_or(if watched || real_rover { 1.0 } else { 10.0 }),
        emergency_at_s: args.emergency_at.0,
        log: args.log.clone(),
        verbose: !args.json,
        wall_limit: if watched {
            Duration::from_secs(6 * 3600)
        } else {
            Duration::from_secs(300)
        },
        stop: None,
    };
    if !(opts.speedup.is_finite() && opts.speedup >= 0.1 && opts.speedup <= 1000.0) {
        bail!("--speedup must be between 0.1 and 1000");
    }
    // The demo gives up after its wall-time limit: an emergency later than that
    // much mission time would never come.
    let horizon_s = opts.wall_limit.as_secs_f64() * opts.speedup;
    if let Some(at_s) = opts.emergency_at_s.filter(|&s| s > horizon_s) {
        bail!(
            "--emergency-at {at_s} is beyond the demo's mission horizon of {horizon_s} s              ({} s of wall time at {}x) - give an earlier time or a higher --speedup",
            opts.wall_limit.as_secs(),
            opts.speedup
        );
    }
    let json = args.json;
    let out = |line: &str| {
        if !json {
            println!("{line}");
        }
    };
    let rt = runtime()?;
    // Ctrl-C or SIGTERM ends the mission early, its summary logged; the UI then
    // does not stay up either.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut opts = opts;
    opts.stop = Some(stop_rx.clone());
    rt.block_on(async {
        let signal = interrupted();
        tokio::spawn(async move {
            signal.await;
            let _ = stop_tx.send(true);
        });
    });
    let (summary, served) = match ui {
        None => (rt.block_on(demo::run_demo(&opts, out))?, None),
        Some(addr) => {
            let (summary, bound) = rt.block_on(super::web_ui::demo(&opts, addr, json, out))?;
            (summary, Some(bound))
        }
    };
    for line in demo::summary_lines(&summary.mission) {
        println!("{line}");
    }
    for line in demo::real_rover_lines(&summary.real_rovers) {
        println!("{line}");
    }
    if json {
        println!("{}", demo::summary_json(&summary));
    }
    if let Some(addr) = served.filter(|_| watched && !*stop_rx.borrow()) {
        // The UI keeps showing the final state until the person is done with it.
        rt.block_on(super::web_ui::hold(addr));
    }
    Ok(())
}

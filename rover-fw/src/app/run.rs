//! `rover-fw run --config FILE`: the rover as a mission agent. Opens the devices,
//! starts every loop of the stack (localisation, goal management, control, the
//! servo line's writer), connects to the base station and runs the agent until
//! SIGTERM or SIGINT, when it stops the wheels, says goodbye if it can and exits 0.
//! With cameras (and `navigation.enabled`), a Goto goes through the navigation loop.
//! Once the stack is up it prints one JSON line on stdout, `{"agent", "base_station"}`,
//! its ready line.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context as _;
use nix::sys::signal::{SigSet, Signal};

use super::devices::Devices;
use super::nav_setup::start_nav_loop;
use crate::agent::body::{MissionFrame, NavBody};
use crate::agent::camera::Camera;
use crate::agent::camera::sim::SimCamera;
use crate::agent::energy::EnergyMeter;
use crate::agent::key_file::load_key;
use crate::agent::link::{Connector, LinkClient, LinkTiming, rover_hello};
use crate::agent::mission::{Mission, MissionRules, TaskEntry};
use crate::agent::picture::{PictureRoutine, PictureSettings, TiltServo};
use crate::agent::runner::Agent;
use crate::agent::tasks::ThreadExecutor;
use crate::agent::transport::{RadioConnector, TcpConnector};
use crate::config::agent::CameraBackend;
use crate::config::{Config, Endpoint};
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{ServoAddress, ServoPosition};
use crate::nav::pose::Pose;
use crate::navigation::NavLoop;
use crate::runtime::clock::{Clock, SystemClock};
use crate::runtime::drive_path::measure_gyro_bias;
use crate::runtime::servo_writer::ServoHandle;
use crate::runtime::stack::NavStack;

/// How often the agent steps: messages are taken and Updates paced at this rate.
const AGENT_PERIOD: Duration = Duration::from_millis(5);
/// How often the loops' statistics are logged.
const STATUS_PERIOD: Duration = Duration::from_secs(30);

/// Asks the process to end: set by SIGTERM or SIGINT, or by a caller.
#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// Asks for the end.
    pub fn request(&self) {
        self.0.store(true, Ordering::Release);
    }

    /// Whether the end was asked for.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }

    /// Blocks SIGTERM and SIGINT on this thread (and so on every thread it starts
    /// from now on) and waits for them on a thread of its own, which asks for the
    /// end. Call it before any other thread is started.
    pub fn on_signals() -> anyhow::Result<Self> {
        let shutdown = Self::default();
        let mut signals = SigSet::empty();
        signals.add(Signal::SIGTERM);
        signals.add(Signal::SIGINT);
        signals
            .thread_block()
            .context("cannot block SIGTERM and SIGINT")?;
        let flag = shutdown.clone();
        std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                if let Ok(signal) = signals.wait() {
                    tracing::info!(?signal, "signal: stopping");
                }
                flag.request();
            })
            .context("cannot start the signal thread")?;
        Ok(shutdown)
    }
}

/// Runs the agent of `config_path` until `shutdown`; device paths relative to
/// `device_dir` when given.
pub fn run(
    config_path: &Path,
    device_dir: Option<&Path>,
    shutdown: &Shutdown,
) -> anyhow::Result<()> {
    let config = Config::load(config_path, device_dir).context("cannot start the agent")?;
    config
        .validate_for_run()
        .with_context(|| format!("config {} cannot run a mission", config_path.display()))?;
    let key = match &config.link.key_file {
        Some(path) => Some(load_key(path).context("cannot start the agent")?),
        None => None,
    };
    match config.link.endpoint() {
        Some(Endpoint::Tcp { host, port }) => {
            run_with(&config, TcpConnector::new(host, port), key, shutdown)
        }
        Some(Endpoint::Serial { path, baud }) => {
            run_with(&config, RadioConnector::new(path, baud), key, shutdown)
        }
        // validate_for_run has refused a config without one.
        None => anyhow::bail!("config {} names no base station", config_path.display()),
    }
}

fn run_with<C: Connector>(
    config: &Config,
    connector: C,
    key: Option<protocol::Key>,
    shutdown: &Shutdown,
) -> anyhow::Result<()> {
    let mut nav = config.nav_settings();
    tracing::info!(name = %config.agent.name, "opening the devices");
    let Devices {
        servos,
        mut imu,
        odometry,
    } = Devices::open(config).context("cannot start the agent")?;
    let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
    measure_gyro_bias(&mut imu, clock.as_ref(), &mut nav).context("cannot start the agent")?;
    let picture = picture_routine(config, servos.line())?;
    let nav_line = servos.line();
    let stack = NavStack::new(&nav, Pose::default(), imu, odometry, servos);
    let shared = Arc::clone(&stack.shared);
    let nav_loop = start_nav_loop(config, Arc::clone(&shared), nav_line, Arc::clone(&clock))
        .context("cannot start the agent")?;
    let loops = {
        let (clock, shared, shutdown) = (Arc::clone(&clock), Arc::clone(&shared), shutdown.clone());
        std::thread::Builder::new()
            .name("nav-loops".into())
            .spawn(move || {
                stack
                    .loops
                    .run_threaded(clock, shared, Duration::from_millis(20), move |_| {
                        shutdown.requested()
                    })
            })
            .context("cannot start the navigation loops")?
    };
    let mut agent = build_agent(
        config,
        connector,
        key,
        Arc::clone(&shared),
        (&nav, nav_loop),
        picture,
        clock.now(),
    )?;
    let to = config
        .link
        .endpoint()
        .map(|e| e.to_string())
        .unwrap_or_default();
    tracing::info!(%to, "agent running");
    // The one stdout line: a supervisor (the base station's demo) waits for it to
    // know the devices are open and the stack is up.
    println!(
        "{}",
        serde_json::json!({ "agent": config.agent.name, "base_station": to })
    );
    let mut next_status = clock.now() + STATUS_PERIOD;
    while !shutdown.requested() && shared.running() {
        let now = clock.now();
        agent.step(now);
        if now >= next_status {
            next_status = now + STATUS_PERIOD;
            for stats in shared.status().loops {
                tracing::info!(?stats, "loop");
            }
        }
        clock.sleep_until(now + AGENT_PERIOD);
    }
    agent.say_goodbye(clock.now());
    shared.failsafe().hold();
    shutdown.request();
    shared.shut_down();
    let _ = loops.join();
    let stop = shared.failsafe().stop_record();
    if stop.is_sent() {
        tracing::info!("stopped: wheels stopped");
    } else {
        tracing::error!(%stop, "stopped, but {stop}");
    }
    Ok(())
}

fn build_agent<C: Connector>(
    config: &Config,
    connector: C,
    key: Option<protocol::Key>,
    shared: Arc<crate::runtime::shared::Shared>,
    (nav, nav_loop): (&crate::config::NavConfig, Option<NavLoop>),
    picture: Option<PictureRoutine>,
    now: Duration,
) -> anyhow::Result<Agent<C, NavBody, ThreadExecutor>> {
    let name = protocol::name(&config.agent.name).context("agent.name is too long")?;
    let competences: Vec<_> = config
        .agent
        .competences
        .iter()
        .filter_map(|c| protocol::name(c))
        .collect();
    let link = &config.link;
    let timing = LinkTiming {
        link_timeout: Duration::from_secs_f64(link.link_timeout_s),
        retry: Duration::from_secs_f64(link.retry_s),
        silent_reconnect: Duration::from_secs_f64(link.silent_reconnect_s),
    };
    let client = LinkClient::new(
        connector,
        rover_hello(name, &competences),
        link.framing,
        key,
        timing,
    );
    let rules = MissionRules {
        link_timeout: timing.link_timeout,
        arrival_tolerance_m: config.agent.arrival_tolerance_m,
        update_period: Duration::from_secs_f64(1.0 / config.agent.update_hz),
    };
    let tasks: BTreeMap<String, TaskEntry> = config
        .tasks
        .iter()
        .filter_map(|(name, task)| {
            let kind = task.kind()?;
            Some((
                name.clone(),
                TaskEntry {
                    kind,
                    energy: task.energy,
                },
            ))
        })
        .collect();
    let mission = Mission::new(rules, tasks, EnergyMeter::new(&config.energy), now);
    let frame = MissionFrame {
        origin: Pose {
            x: config.agent.start[0],
            y: config.agent.start[1],
            heading: config.agent.start_heading_rad,
        },
    };
    let body = NavBody::new(shared, nav, frame);
    let body = match nav_loop {
        Some(nav_loop) => body.with_navigation(nav_loop),
        None => body,
    };
    Ok(Agent::new(
        client,
        mission,
        body,
        ThreadExecutor::new(picture),
        link.image_bytes_per_s,
    ))
}

/// The camera tilt servo, on the servo line's writer.
struct Tilt {
    line: ServoHandle<SerialPort, StdDelay>,
    servo: ServoAddress,
}

impl TiltServo for Tilt {
    fn tilt_to(&mut self, position: ServoPosition) -> Result<(), String> {
        let servo = self.servo;
        self.line
            .set_targets(|s| s.set_target::<SerialError>(servo, position))
            .map_err(|e| e.to_string())?;
        let health = self.line.health();
        match health.last_error {
            Some(err) if health.consecutive_failures > 0 => Err(err.to_string()),
            _ => Ok(()),
        }
    }
}

fn picture_routine(
    config: &Config,
    line: ServoHandle<SerialPort, StdDelay>,
) -> anyhow::Result<Option<PictureRoutine>> {
    let c = &config.camera;
    let timeout = Duration::from_millis(u64::from(c.timeout_ms));
    let camera: Box<dyn Camera> = match c.backend {
        CameraBackend::None => return Ok(None),
        CameraBackend::Sim => Box::new(SimCamera::new(c.path.clone(), c.side, timeout)),
        #[cfg(feature = "v4l2")]
        CameraBackend::V4l2 => Box::new(crate::agent::camera::v4l2::V4l2Camera::new(
            c.path.clone(),
            c.width,
            c.height,
            timeout,
        )),
        #[cfg(not(feature = "v4l2"))]
        CameraBackend::V4l2 => {
            anyhow::bail!("camera.backend = \"v4l2\" needs a rover-fw built with --features v4l2")
        }
    };
    if c.backend == CameraBackend::V4l2 && !c.path.exists() {
        anyhow::bail!(
            "camera {} does not exist - check camera.path and that the camera is plugged in",
            c.path.display()
        );
    }
    let [board, servo] = config.sv203.servos.camera_tilt;
    let servo = crate::config::devices::servo_address([board, servo])
        .context("sv203.servos.camera_tilt is not a servo")?;
    let settings = PictureSettings {
        horizon: ServoPosition(c.horizon_position),
        rest: ServoPosition(c.rest_position),
        settle: Duration::from_millis(u64::from(c.settle_ms)),
        downscale: c.downscale,
    };
    Ok(Some(PictureRoutine::new(
        camera,
        Box::new(Tilt { line, servo }),
        settings,
    )))
}

//! The demo's rover on the real stack: hal-sim's devices and `rover-fw run` as child
//! processes of this very binary (its hidden `device-sim` and `rover` subcommands),
//! on hal-sim's pseudo-terminals in a scratch directory. Both are ended and reaped,
//! and the directory removed, when the [`RealRover`] is dropped, whichever way the
//! demo ends. At the end, what the rover believed is set against hal-sim's truth.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;
use tokio::sync::oneshot;

use crate::planner::scenario::{AgentSpec, Scenario};

/// Longest wait for a child's ready line: hal-sim opens its ports in well under a
/// second, the rover opens its devices and measures its gyro bias (about 2 s).
pub const READY_TIMEOUT: Duration = Duration::from_secs(30);
/// A child has this long to end after SIGTERM before it is killed.
const EXIT_GRACE: Duration = Duration::from_secs(5);
/// Longest wait for one answer of hal-sim's control socket.
const TRUTH_TIMEOUT: Duration = Duration::from_secs(2);
/// Lines of a child's log quoted in an error.
const LOG_TAIL_LINES: usize = 15;
/// The rover's cruise speed is the scenario's speed of the agent, within what the
/// lab rover can drive (rover-fw: nav.speed.max_level * mps_per_level), m/s.
const CRUISE_SPEED_MPS: std::ops::RangeInclusive<f64> = 0.05..=0.12;
/// How long the rover waits for an IMU reply, ms (rover-fw's default is 100, for
/// the real unit on its own board).
const IMU_REPLY_TIMEOUT_MS: i64 = 300;
/// The rover announces at most this many competences in its Hello.
const MAX_COMPETENCES: usize = 8;

/// A point in the mission frame, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
}

impl Point {
    /// Distance to `other`, m.
    pub fn distance(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Where the real rover believed it was at the end against where it truly was.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealRoverReport {
    /// Agent id.
    pub name: String,
    /// Its last reported position (its own localisation), mission frame.
    pub believed: Point,
    /// hal-sim's ground truth at the same time, mission frame.
    pub truth: Point,
    /// Tasks it took part in that were done.
    pub tasks_done: usize,
}

impl RealRoverReport {
    /// Localisation error at the end, m.
    pub fn error_m(&self) -> f64 {
        self.believed.distance(self.truth)
    }
}

/// Why the real rover could not be started or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RealRoverError {
    /// The scenario has no rover to run on the real stack.
    #[error("scenario {0} has no rover to run on the real stack - use --sim-only")]
    NoRover(String),
    /// This program's path is unknown, so it cannot start itself.
    #[error("cannot find this program to start the real rover: {0}")]
    CurrentExe(std::io::Error),
    /// The scratch directory or a file in it could not be written.
    #[error("cannot write {path} for the real rover: {source}")]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A child process could not be started.
    #[error("cannot start {what}: {source}")]
    Spawn {
        /// Which child.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A child ended, or said nothing, before its ready line.
    #[error("{what} {how} before it was ready; its log ({log_path}) ends:\n{log}")]
    NotReady {
        /// Which child.
        what: &'static str,
        /// "exited (status)" or "said nothing for 30 s".
        how: String,
        /// The log file.
        log_path: PathBuf,
        /// The last lines of its log.
        log: String,
    },
    /// hal-sim's ready line does not name its devices.
    #[error("hal-sim's ready line is not the JSON expected: {0}")]
    ReadyLine(String),
    /// The rover's config could not be written as TOML.
    #[error("cannot write the rover's config: {0}")]
    Config(#[from] toml::ser::Error),
    /// hal-sim's truth could not be read.
    #[error(transparent)]
    Truth(#[from] rover_fw::app::truth::TruthError),
}

/// hal-sim and `rover-fw run` for one agent of the scenario. Dropping it ends both
/// (the rover first, so it stops its wheels on live devices) and removes the
/// scratch directory.
pub struct RealRover {
    name: String,
    origin: Point,
    dir: PathBuf,
    rover: Option<Supervised>,
    sim: Option<Supervised>,
}

impl RealRover {
    /// The agent of `scenario` the demo runs on the real stack: its first rover.
    pub fn pick(scenario: &Scenario) -> Result<&AgentSpec, RealRoverError> {
        scenario
            .agents
            .iter()
            .find(|a| a.kind == crate::planner::scenario::AgentKind::Rover)
            .ok_or_else(|| RealRoverError::NoRover(scenario.name.clone()))
    }

    /// Starts hal-sim, waits for its ready line, writes the rover's config for
    /// `agent` of `scenario` and starts `rover-fw run` against `executive`, then
    /// waits for its ready line. `out` gets a line at each step.
    pub async fn start(
        scenario: &Scenario,
        agent: &AgentSpec,
        executive: SocketAddr,
        seed: u64,
        out: &mut impl FnMut(&str),
    ) -> Result<Self, RealRoverError> {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let exe = std::env::current_exe().map_err(RealRoverError::CurrentExe)?;
        let dir = std::env::temp_dir().join(format!(
            "basestation-demo-{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        let write_err = |path: &Path| {
            let path = path.to_owned();
            move |source| RealRoverError::Write { path, source }
        };
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(write_err(&dir))?;
        let mut me = Self {
            name: agent.id.clone(),
            origin: Point {
                x: agent.position[0],
                y: agent.position[1],
            },
            dir,
            rover: None,
            sim: None,
        };
        out(&format!(
            "demo: starting hal-sim's devices in {}",
            me.dir.display()
        ));
        let seed = seed.to_string();
        let dir_arg = me.dir.as_os_str();
        let (sim, line) = Supervised::spawn(
            "hal-sim",
            Command::new(&exe)
                .args(["device-sim", "--seed", &seed, "--dir"])
                .arg(dir_arg),
            &me.dir.join("hal-sim.log"),
        )?;
        let sim = me.sim.insert(sim);
        let line = sim.ready(line).await?;
        let devices: serde_json::Value =
            serde_json::from_str(&line).map_err(|_| RealRoverError::ReadyLine(line.clone()))?;
        if devices.get("sv203").is_none() {
            return Err(RealRoverError::ReadyLine(line));
        }
        let config = me.dir.join("rover.toml");
        std::fs::write(&config, rover_config(scenario, agent, executive)?)
            .map_err(write_err(&config))?;
        out(&format!(
            "demo: starting rover-fw run as {} on hal-sim's ports",
            agent.id
        ));
        let (rover, line) = Supervised::spawn(
            "rover-fw run",
            Command::new(&exe)
                .args(["rover", "run", "--config"])
                .arg(&config)
                .arg("--device-dir")
                .arg(dir_arg)
                .env("RUST_LOG", "info"),
            &me.dir.join("rover.log"),
        )?;
        me.rover.insert(rover).ready(line).await?;
        out(&format!(
            "demo: {} is up on the real stack, connecting to {executive}",
            agent.id
        ));
        Ok(me)
    }

    /// The agent id.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// hal-sim's truth now, in the mission frame. hal-sim's built-in world starts
    /// the rover at its origin facing +x, and the rover's config starts it at its
    /// scenario position facing +x, so the frames differ by that position alone.
    pub fn truth(&self) -> Result<Point, RealRoverError> {
        let pose =
            rover_fw::app::truth::query_truth(&self.dir.join("control.sock"), TRUTH_TIMEOUT)?;
        Ok(Point {
            x: self.origin.x + pose.x,
            y: self.origin.y + pose.y,
        })
    }
}

impl Drop for RealRover {
    fn drop(&mut self) {
        // The rover first: it stops its wheels while the devices still answer.
        drop(self.rover.take());
        drop(self.sim.take());
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The rover's config: hal-sim's devices (as rover-fw/examples/sim.toml names
/// them), the agent's name, competences, start, speed and energy from the scenario,
/// the picture routine on hal-sim's cameras, and a timed stand-in for every other
/// task type of the scenario the rover has a competence for.
fn rover_config(
    scenario: &Scenario,
    agent: &AgentSpec,
    executive: SocketAddr,
) -> Result<String, toml::ser::Error> {
    use toml::{Table, Value};
    let table = |pairs: Vec<(&str, Value)>| -> Value {
        Value::Table(pairs.into_iter().map(|(k, v)| (k.to_owned(), v)).collect())
    };
    let s = |v: &str| Value::String(v.to_owned());
    let mut tasks = Table::new();
    for task in &scenario.tasks {
        if !task
            .competences
            .iter()
            .any(|c| agent.competences.contains(c))
        {
            continue;
        }
        let mut entry = Table::new();
        if task.kind.starts_with("TAKE_PICTURE") {
            entry.insert("routine".into(), s("take_picture"));
        } else {
            entry.insert("simulated".into(), Value::Boolean(true));
            let duration_s = task.duration.clamp(0.1, 3600.0);
            entry.insert("duration_s".into(), Value::Float(duration_s));
        }
        entry.insert("energy".into(), Value::Float(task.energy));
        tasks
            .entry(task.kind.clone())
            .or_insert(Value::Table(entry));
    }
    let config = table(vec![
        ("sv203", table(vec![("path", s("sv203"))])),
        (
            "imu",
            table(vec![
                ("path", s("gx1")),
                // hal-sim shares a loaded laptop with the base station: a reply
                // late by a scheduler slice must not fault the localisation loop.
                ("reply_timeout_ms", Value::Integer(IMU_REPLY_TIMEOUT_MS)),
            ]),
        ),
        (
            "counter",
            table(vec![("backend", s("socket")), ("path", s("counter.sock"))]),
        ),
        (
            "agent",
            table(vec![
                ("name", s(&agent.id)),
                (
                    "competences",
                    Value::Array(
                        agent
                            .competences
                            .iter()
                            .take(MAX_COMPETENCES)
                            .map(|c| s(c))
                            .collect(),
                    ),
                ),
                (
                    "start",
                    Value::Array(vec![
                        Value::Float(agent.position[0]),
                        Value::Float(agent.position[1]),
                    ]),
                ),
                ("start_heading_rad", Value::Float(0.0)),
            ]),
        ),
        (
            "link",
            table(vec![
                ("tcp", s(&executive.to_string())),
                ("retry_s", Value::Float(0.5)),
            ]),
        ),
        (
            "energy",
            table(vec![
                ("initial", Value::Float(agent.energy)),
                ("per_metre", Value::Float(agent.energy_per_meter)),
            ]),
        ),
        (
            "camera",
            table(vec![("backend", s("sim")), ("path", s("control.sock"))]),
        ),
        (
            "nav",
            table(vec![(
                "goal",
                table(vec![(
                    "cruise_speed_mps",
                    Value::Float(
                        agent
                            .speed
                            .clamp(*CRUISE_SPEED_MPS.start(), *CRUISE_SPEED_MPS.end()),
                    ),
                )]),
            )]),
        ),
        ("tasks", Value::Table(tasks)),
    ]);
    toml::to_string(&config)
}

/// A child process that is ended (SIGTERM, then SIGKILL past [`EXIT_GRACE`]) and
/// reaped when dropped. Its stderr goes to a log file; its stdout's first line is
/// its ready line.
struct Supervised {
    what: &'static str,
    child: Child,
    log: PathBuf,
}

impl Supervised {
    /// Starts `command`; the receiver gets its first stdout line.
    fn spawn(
        what: &'static str,
        command: &mut Command,
        log: &Path,
    ) -> Result<(Self, oneshot::Receiver<String>), RealRoverError> {
        let file = std::fs::File::create(log).map_err(|source| RealRoverError::Write {
            path: log.to_owned(),
            source,
        })?;
        let mut child = command
            // An error is one message in the log, not a backtrace.
            .env("RUST_LIB_BACKTRACE", "0")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(file)
            .spawn()
            .map_err(|source| RealRoverError::Spawn { what, source })?;
        let (tx, rx) = oneshot::channel();
        if let Some(stdout) = child.stdout.take() {
            std::thread::spawn(move || {
                let mut lines = BufReader::new(stdout).lines().map_while(Result::ok);
                if let Some(first) = lines.next() {
                    let _ = tx.send(first);
                }
                // Read on to the end, so the child never writes into a closed pipe.
                lines.for_each(drop);
            });
        }
        let me = Self {
            what,
            child,
            log: log.to_owned(),
        };
        Ok((me, rx))
    }

    /// Waits for the ready line, at most [`READY_TIMEOUT`].
    async fn ready(&mut self, line: oneshot::Receiver<String>) -> Result<String, RealRoverError> {
        let how = match tokio::time::timeout(READY_TIMEOUT, line).await {
            Ok(Ok(line)) => return Ok(line),
            // Its stdout closed: it has ended, or is about to.
            Ok(Err(_)) => {
                let deadline = Instant::now() + Duration::from_secs(2);
                loop {
                    match self.child.try_wait() {
                        Ok(Some(status)) => break format!("exited ({status})"),
                        Ok(None) if Instant::now() < deadline => {
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                        _ => break "closed its output".to_owned(),
                    }
                }
            }
            Err(_) => format!("said nothing for {READY_TIMEOUT:?}"),
        };
        Err(RealRoverError::NotReady {
            what: self.what,
            how,
            log_path: self.log.clone(),
            log: log_tail(&self.log),
        })
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(Some(_))) {
            return;
        }
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        if nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).is_ok() {
            let deadline = Instant::now() + EXIT_GRACE;
            while Instant::now() < deadline {
                if matches!(self.child.try_wait(), Ok(Some(_))) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            tracing::warn!(
                "{} did not end within {EXIT_GRACE:?} of SIGTERM: killed",
                self.what
            );
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The last lines of a log file (empty when it cannot be read).
fn log_tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(LOG_TAIL_LINES)..].join("\n")
}

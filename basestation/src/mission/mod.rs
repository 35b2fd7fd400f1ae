//! The mission configuration: `basestation run --mission mission.toml`.
//!
//! One file says which scenario is flown, how each agent is reached (TCP or a serial
//! radio, binary or the thesis's text framing, an optional signing key), the planner's
//! budgets (thesis 3.3: a long initial plan, a 0.5 s emergency re-plan, a longer
//! re-plan for other deviations), the timeouts, the UI address and the mission log.
//! Everything is validated at load, and every error names the key to fix.
//! `basestation/examples/mission.toml` is the documented example.

mod keys;
mod sim;

use std::collections::HashSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use protocol::Framing;
use serde::Deserialize;

use crate::planner::builtin;
use crate::planner::scenario::Scenario;

pub use keys::{KeyFileError, MAX_KEY_FILE_BYTES, load_key, load_key_bytes};
pub use sim::{SimConfig, SimEvent, SimEventKind};

/// Why a mission file cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MissionError {
    /// The file could not be read.
    #[error("cannot read mission file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML does not parse into the mission structure.
    #[error("{path}: not a valid mission file: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What the parser said, with the line.
        message: String,
    },
    /// A value is out of range or inconsistent; `key` names it.
    #[error("{path}: {key}: {rule}")]
    Invalid {
        /// The file.
        path: String,
        /// The offending key, e.g. `agent[1].baud`.
        key: String,
        /// What the value must be.
        rule: String,
    },
    /// The scenario the mission names cannot be loaded.
    #[error("{path}: scenario: {source}")]
    Scenario {
        /// The mission file.
        path: String,
        /// Why the scenario failed.
        source: crate::planner::scenario::ScenarioError,
    },
    /// A key file is missing, not a regular file, too large, malformed, or readable
    /// by others.
    #[error("{path}: {key}: {source}")]
    Key {
        /// The mission file.
        path: String,
        /// The offending key, e.g. `agent[0].key_file`.
        key: String,
        /// What is wrong with the file and how to fix it.
        source: KeyFileError,
    },
}

/// How the base station reaches one agent.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransportKind {
    /// The agent connects to the executive's TCP listener (Wi-Fi).
    Tcp,
    /// The executive opens a serial radio modem on this machine.
    Serial,
}

/// One agent's link settings as the file states them.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentLink {
    /// Agent id; must be an agent of the scenario.
    pub id: String,
    /// TCP (default) or serial.
    #[serde(default = "default_transport")]
    pub transport: TransportKind,
    /// Binary (default) or text.
    #[serde(default)]
    pub framing: Framing,
    /// Shared signing key file (32 raw bytes or 64 hex digits, owner-only mode).
    #[serde(default)]
    pub key_file: Option<PathBuf>,
    /// Serial device the base station opens (serial transport).
    #[serde(default)]
    pub device: Option<PathBuf>,
    /// Serial baud rate (serial transport); 57600 for the usual telemetry radios.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// The far end's device, used by `sim-agent` when it replaces this agent on a
    /// serial link (for example the other side of a pty pair).
    #[serde(default)]
    pub agent_device: Option<PathBuf>,
    /// The key loaded from `key_file` (filled in at load).
    #[serde(skip)]
    pub key: Option<protocol::Key>,
}

fn default_transport() -> TransportKind {
    TransportKind::Tcp
}
fn default_baud() -> u32 {
    57_600
}

/// Planner time limits (thesis 3.3 and 4.2.4).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// The plan before the mission starts, s.
    pub initial_s: f64,
    /// The re-plan after an emergency help request, s (thesis: 0.5 s).
    pub emergency_s: f64,
    /// The re-plan after any other deviation, s (thesis: 10 s).
    pub replan_s: f64,
    /// Search threads. Default 1, so the re-plans of a running mission leave a core
    /// to the link server and the monitor on a two-core laptop.
    pub threads: usize,
    /// Seed of the randomised search.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            initial_s: 2.0,
            emergency_s: 0.5,
            replan_s: 10.0,
            threads: 1,
            seed: 0,
        }
    }
}

/// Link and monitor timing.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorConfig {
    /// An agent silent this long (wall s) is lost (`spec/protocol.md`: 2.0 s).
    pub agent_timeout_s: f64,
    /// The agents' own link timeout (wall s; `spec/protocol.md`: 1.0 s): a rover
    /// that heard nothing for this long has stopped and will not resume its Goto by
    /// itself, so the executive sends the step under way again when it hears from an
    /// agent after a silence this long.
    pub link_timeout_s: f64,
    /// A connection that has not said Hello within this time is closed, s.
    pub hello_timeout_s: f64,
    /// Heartbeat period to every agent, s (below the rover's 1 s link timeout).
    pub heartbeat_s: f64,
    /// Monitor rate, Hz (thesis 3.3: 10 Hz).
    pub rate_hz: f64,
    /// A Goto has finished when the agent is this close to its goal, m.
    pub arrival_tolerance_m: f64,
    /// Window over which an agent's progress along its traverse is averaged, wall s.
    pub late_window_s: f64,
    /// Predicted delay (mission s) above which the team is re-planned; smaller delays
    /// only shift the schedule of dependent actions.
    pub late_replan_s: f64,
    /// How often a failed task is planned again before it is given up.
    pub max_task_retries: u32,
    /// Wall s to wait for the whole team to say Hello before the first plan is made
    /// without the agents still missing (they are planned in when they arrive).
    pub team_timeout_s: f64,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        Self {
            agent_timeout_s: 2.0,
            link_timeout_s: 1.0,
            hello_timeout_s: 5.0,
            heartbeat_s: 0.5,
            rate_hz: 10.0,
            arrival_tolerance_m: 0.5,
            late_window_s: 3.0,
            late_replan_s: 30.0,
            max_task_retries: 1,
            team_timeout_s: 30.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MissionFile {
    scenario: String,
    #[serde(default = "default_listen")]
    listen: String,
    #[serde(default)]
    ui: Option<String>,
    #[serde(default)]
    log: Option<PathBuf>,
    #[serde(default = "default_speedup")]
    speedup: f64,
    #[serde(default)]
    planner: PlannerConfig,
    #[serde(default)]
    monitor: MonitorConfig,
    #[serde(default, rename = "agent")]
    agents: Vec<AgentLink>,
    #[serde(default)]
    sim: SimConfig,
}

fn default_listen() -> String {
    "127.0.0.1:7400".into()
}
fn default_speedup() -> f64 {
    1.0
}

/// A validated mission.
#[derive(Debug, Clone)]
pub struct Mission {
    /// The scenario flown.
    pub scenario: Scenario,
    /// Address of the agents' TCP listener.
    pub listen: SocketAddr,
    /// Address the web UI serves on unless `--ui` says otherwise.
    pub ui: Option<SocketAddr>,
    /// Mission log file (MCAP); `None` disables the log.
    pub log: Option<PathBuf>,
    /// Mission clock rate against the wall clock: 1 for real agents, higher when every
    /// agent is simulated with the same speed-up.
    pub speedup: f64,
    /// Planner budgets.
    pub planner: PlannerConfig,
    /// Link and monitor timing.
    pub monitor: MonitorConfig,
    /// One entry per scenario agent, in scenario order.
    pub agents: Vec<AgentLink>,
    /// Simulated agents' behaviour.
    pub sim: SimConfig,
}

impl Mission {
    /// Loads and validates a mission file; relative paths are relative to it.
    pub fn load(path: &Path) -> Result<Self, MissionError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| MissionError::Read {
            path: shown.clone(),
            source,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, &shown, base)
    }

    /// Parses and validates mission text; `base` resolves relative paths.
    pub fn from_toml_str(text: &str, origin: &str, base: &Path) -> Result<Self, MissionError> {
        let file: MissionFile = toml::from_str(text).map_err(|e| MissionError::Parse {
            path: origin.into(),
            message: e.to_string(),
        })?;
        let scenario = match builtin::scenario(&file.scenario) {
            Some(s) => s,
            None => Scenario::load(&base.join(&file.scenario)).map_err(|source| {
                MissionError::Scenario {
                    path: origin.into(),
                    source,
                }
            })?,
        };
        let invalid = |key: &str, rule: &str| MissionError::Invalid {
            path: origin.into(),
            key: key.into(),
            rule: rule.into(),
        };
        let listen: SocketAddr = file
            .listen
            .parse()
            .map_err(|_| invalid("listen", "must be an address such as \"127.0.0.1:7400\""))?;
        let ui = match &file.ui {
            Some(u) => Some(
                u.parse()
                    .map_err(|_| invalid("ui", "must be an address such as \"127.0.0.1:8080\""))?,
            ),
            None => None,
        };
        if !(file.speedup.is_finite() && file.speedup >= 0.1 && file.speedup <= 1000.0) {
            return Err(invalid("speedup", "must be between 0.1 and 1000"));
        }
        check_planner(&file.planner).map_err(|(k, r)| invalid(k, r))?;
        check_monitor(&file.monitor).map_err(|(k, r)| invalid(k, r))?;
        file.sim.check().map_err(|(k, r)| invalid(&k, &r))?;
        for (i, e) in file.sim.events.iter().enumerate() {
            if !scenario.agents.iter().any(|a| a.id == e.agent) {
                return Err(invalid(
                    &format!("sim.event[{i}].agent"),
                    "must be an agent of the scenario",
                ));
            }
        }
        let agents = resolve_agents(&scenario, file.agents, base, origin)?;
        Ok(Self {
            scenario,
            listen,
            ui,
            log: file.log.map(|p| base.join(p)),
            speedup: file.speedup,
            planner: file.planner,
            monitor: file.monitor,
            agents,
            sim: file.sim,
        })
    }

    /// A mission over loopback TCP for a scenario, every agent binary and unsigned:
    /// what `demo` and the tests start from.
    pub fn loopback(scenario: Scenario, speedup: f64) -> Self {
        let agents = scenario
            .agents
            .iter()
            .map(|a| Self::loopback_link(&a.id))
            .collect();
        Self {
            scenario,
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            ui: None,
            log: None,
            speedup,
            planner: PlannerConfig::default(),
            monitor: MonitorConfig::default(),
            agents,
            sim: SimConfig::default(),
        }
    }

    /// The link settings of agent `id`.
    pub fn agent(&self, id: &str) -> Option<&AgentLink> {
        self.agents.iter().find(|a| a.id == id)
    }

    /// A planner time limit in seconds as a duration.
    pub fn budget(seconds: f64) -> Duration {
        Duration::from_secs_f64(seconds.max(0.001))
    }
}

fn check_planner(p: &PlannerConfig) -> Result<(), (&'static str, &'static str)> {
    for (key, v) in [
        ("planner.initial_s", p.initial_s),
        ("planner.emergency_s", p.emergency_s),
        ("planner.replan_s", p.replan_s),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
            return Err((
                key,
                "must be a time limit in seconds, above 0 and at most 3600",
            ));
        }
    }
    if p.threads == 0 || p.threads > 64 {
        return Err(("planner.threads", "must be between 1 and 64"));
    }
    Ok(())
}

fn check_monitor(m: &MonitorConfig) -> Result<(), (&'static str, &'static str)> {
    // Durations up to a day, rates up to 1 kHz: beyond these a value is a typo, and
    // it would overflow the timers built from it.
    const DAY_S: f64 = 86_400.0;
    let bounded = [
        ("monitor.agent_timeout_s", m.agent_timeout_s, DAY_S),
        ("monitor.link_timeout_s", m.link_timeout_s, DAY_S),
        ("monitor.hello_timeout_s", m.hello_timeout_s, DAY_S),
        ("monitor.heartbeat_s", m.heartbeat_s, DAY_S),
        ("monitor.rate_hz", m.rate_hz, 1000.0),
        ("monitor.arrival_tolerance_m", m.arrival_tolerance_m, 1.0e6),
        ("monitor.late_window_s", m.late_window_s, DAY_S),
        ("monitor.late_replan_s", m.late_replan_s, DAY_S),
        ("monitor.team_timeout_s", m.team_timeout_s, DAY_S),
    ];
    for (key, v, max) in bounded {
        if !(v.is_finite() && v > 0.0) {
            return Err((key, "must be a positive number"));
        }
        if v > max {
            return Err((
                key,
                "is too large (durations up to 86400 s, rates up to 1000 Hz)",
            ));
        }
    }
    if m.heartbeat_s >= m.agent_timeout_s {
        return Err((
            "monitor.heartbeat_s",
            "must be shorter than monitor.agent_timeout_s",
        ));
    }
    if m.link_timeout_s >= m.agent_timeout_s {
        return Err((
            "monitor.link_timeout_s",
            "must be shorter than monitor.agent_timeout_s",
        ));
    }
    Ok(())
}

fn resolve_agents(
    scenario: &Scenario,
    listed: Vec<AgentLink>,
    base: &Path,
    origin: &str,
) -> Result<Vec<AgentLink>, MissionError> {
    let invalid = |key: String, rule: &str| MissionError::Invalid {
        path: origin.into(),
        key,
        rule: rule.into(),
    };
    let mut seen = HashSet::new();
    for (i, a) in listed.iter().enumerate() {
        if !scenario.agents.iter().any(|s| s.id == a.id) {
            return Err(invalid(
                format!("agent[{i}].id"),
                "must name an agent of the scenario",
            ));
        }
        if !seen.insert(a.id.clone()) {
            return Err(invalid(format!("agent[{i}].id"), "is listed twice"));
        }
        if a.transport == TransportKind::Serial && a.device.is_none() {
            return Err(invalid(
                format!("agent[{i}].device"),
                "is required for a serial transport",
            ));
        }
        if !(1_200..=4_000_000).contains(&a.baud) {
            return Err(invalid(
                format!("agent[{i}].baud"),
                "must be between 1200 and 4000000",
            ));
        }
        if a.key_file.is_some() && a.framing == Framing::Text {
            return Err(invalid(
                format!("agent[{i}].key_file"),
                "the text framing cannot carry signatures - use framing = \"binary\" or drop the key",
            ));
        }
    }
    let mut out = Vec::with_capacity(scenario.agents.len());
    for spec in &scenario.agents {
        let pos = listed.iter().position(|a| a.id == spec.id);
        let mut link = match pos {
            Some(i) => listed[i].clone(),
            None => Mission::loopback_link(&spec.id),
        };
        if let Some(i) = pos {
            link.device = link.device.map(|d| base.join(d));
            link.agent_device = link.agent_device.map(|d| base.join(d));
            if let Some(file) = &link.key_file {
                let file = base.join(file);
                link.key = Some(load_key(&file).map_err(|source| MissionError::Key {
                    path: origin.into(),
                    key: format!("agent[{i}].key_file"),
                    source,
                })?);
                link.key_file = Some(file);
            }
        }
        out.push(link);
    }
    Ok(out)
}

impl Mission {
    fn loopback_link(id: &str) -> AgentLink {
        AgentLink {
            id: id.into(),
            transport: TransportKind::Tcp,
            framing: Framing::Binary,
            key_file: None,
            device: None,
            baud: default_baud(),
            agent_device: None,
            key: None,
        }
    }
}

#[cfg(test)]
mod tests;

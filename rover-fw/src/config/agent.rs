//! The mission-agent sections of the rover's config, used by `rover-fw run`:
//! `[agent]` (who the rover is on the link), `[link]` (how it reaches the base
//! station), `[energy]` (the energy model its Updates report), `[tasks.NAME]` (what
//! each task type does) and `[camera]` (the picture routine's camera). The values
//! are checked by [`super::validation`]; every section has defaults except the base
//! station's address, which `run` needs and `check` and `drive` do not.

use std::collections::BTreeMap;
use std::path::PathBuf;

use protocol::Framing;
use serde::Deserialize;

/// `[agent]`: the rover as the mission knows it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// The agent id the mission gives this rover (its Hello name).
    pub name: String,
    /// What it can do, announced in its Hello (thesis table 4.4 names).
    pub competences: Vec<String>,
    /// Where it starts in the mission frame, metres: dead reckoning starts here.
    pub start: [f64; 2],
    /// Its heading at the start in the mission frame, rad, counter-clockwise from +x.
    pub start_heading_rad: f64,
    /// Updates to the executive per second (spec: 30 Hz from a rover).
    pub update_hz: f64,
    /// A Goto is done, and Arrived reported, within this distance of its goal, m.
    pub arrival_tolerance_m: f64,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            name: "rover1".into(),
            competences: vec!["TAKING_PICTURE".into()],
            start: [0.0, 0.0],
            start_heading_rad: 0.0,
            update_hz: 30.0,
            arrival_tolerance_m: 0.10,
        }
    }
}

/// `[link]`: the base station's address and the link's safety settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkConfig {
    /// The base station over TCP (Wi-Fi), `host:port`.
    pub tcp: Option<String>,
    /// The base station over a serial radio modem: its device.
    pub serial: Option<PathBuf>,
    /// The radio's baud rate.
    pub baud: u32,
    /// `"binary"` (default) or `"text"` (the thesis's legacy framing).
    pub framing: Framing,
    /// Key file (32 raw bytes or 64 hex digits, owner-only permissions): every
    /// frame is signed and checked when given. Binary framing only.
    pub key_file: Option<PathBuf>,
    /// No valid frame from the executive for this long stops the wheels, s
    /// (spec: 1.0).
    pub link_timeout_s: f64,
    /// Wait between connection attempts, and between Hellos while no Welcome
    /// comes, s.
    pub retry_s: f64,
    /// A TCP link silent for this long is closed and dialled again, s: a
    /// half-open connection never recovers by itself.
    pub silent_reconnect_s: f64,
    /// Image bytes sent per second while a picture goes out, so Updates keep
    /// flowing and a radio is not flooded.
    pub image_bytes_per_s: f64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            tcp: None,
            serial: None,
            baud: 57_600,
            framing: Framing::Binary,
            key_file: None,
            link_timeout_s: 1.0,
            retry_s: 1.0,
            silent_reconnect_s: 5.0,
            image_bytes_per_s: 64_000.0,
        }
    }
}

/// Where the base station is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// TCP: a host name or address and a port.
    Tcp {
        /// Host name or address.
        host: String,
        /// Port.
        port: u16,
    },
    /// A serial radio modem.
    Serial {
        /// Its device.
        path: PathBuf,
        /// Its baud rate.
        baud: u32,
    },
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Tcp { host, port } => write!(f, "tcp {host}:{port}"),
            Self::Serial { path, baud } => write!(f, "serial {} at {baud} baud", path.display()),
        }
    }
}

/// Splits `host:port`; `None` unless the host is non-empty and the port a number
/// from 1 to 65535. An IPv6 address goes in brackets: `[::1]:7070`.
pub fn parse_host_port(text: &str) -> Option<(String, u16)> {
    let (host, port) = text.rsplit_once(':')?;
    let port: u16 = port.parse().ok().filter(|&p| p != 0)?;
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    let plain = |c: char| c.is_ascii_alphanumeric() || "-._:".contains(c);
    (!host.is_empty() && host.chars().all(plain)).then(|| (host.to_owned(), port))
}

impl LinkConfig {
    /// The configured endpoint; `None` when neither `tcp` nor `serial` is given
    /// (validation refuses both at once and an unparsable address).
    pub fn endpoint(&self) -> Option<Endpoint> {
        if let Some(text) = &self.tcp {
            let (host, port) = parse_host_port(text)?;
            return Some(Endpoint::Tcp { host, port });
        }
        self.serial.as_ref().map(|path| Endpoint::Serial {
            path: path.clone(),
            baud: self.baud,
        })
    }
}

/// `[energy]`: the energy model behind the Updates' energy (spec/planning.md: a
/// traverse costs distance times energy per metre, a task its own energy).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnergyConfig {
    /// Energy at start, energy units (the scenario's `energy` of this agent).
    pub initial: f64,
    /// Cost per metre driven (the scenario's `energy_per_meter`).
    pub per_metre: f64,
    /// Cost per second of running, driving or not (electronics, heaters).
    pub per_second: f64,
}

impl Default for EnergyConfig {
    fn default() -> Self {
        Self {
            initial: 400.0,
            per_metre: 1.0,
            per_second: 0.0,
        }
    }
}

/// What a task type's routine is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Routine {
    /// Thesis 7.2: tilt the cameras to the horizon, take a picture, tilt them back,
    /// send the image.
    TakePicture,
}

/// `[tasks.NAME]`: one task type. Exactly one of `routine`, `simulated` or
/// `refused` says what the rover does with it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// A routine on the rover's hardware.
    pub routine: Option<Routine>,
    /// A timed stand-in for hardware the rover does not have: it waits
    /// `duration_s` and succeeds, and says so in the log.
    pub simulated: bool,
    /// Refuses the task with this reason.
    pub refused: Option<String>,
    /// How long a simulated task takes, s.
    pub duration_s: f64,
    /// Energy the task costs, charged when it ends (the scenario's task `energy`).
    pub energy: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            routine: None,
            simulated: false,
            refused: None,
            duration_s: 5.0,
            energy: 0.0,
        }
    }
}

/// What the rover does with one task type.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskKind {
    /// Runs a routine.
    Routine(Routine),
    /// Waits and succeeds.
    Simulated {
        /// How long, s.
        duration_s: f64,
    },
    /// Fails at once with the reason.
    Refused(String),
}

impl TaskConfig {
    /// What the entry asks for; `None` unless exactly one kind is given.
    pub fn kind(&self) -> Option<TaskKind> {
        match (self.routine, self.simulated, &self.refused) {
            (Some(r), false, None) => Some(TaskKind::Routine(r)),
            (None, true, None) => Some(TaskKind::Simulated {
                duration_s: self.duration_s,
            }),
            (None, false, Some(reason)) => Some(TaskKind::Refused(reason.clone())),
            _ => None,
        }
    }
}

/// The default task table: the thesis's two picture tasks on the camera.
pub fn default_tasks() -> BTreeMap<String, TaskConfig> {
    ["TAKE_PICTURE", "TAKE_PICTURE_APPROVAL"]
        .into_iter()
        .map(|name| {
            let entry = TaskConfig {
                routine: Some(Routine::TakePicture),
                energy: 2.0,
                ..TaskConfig::default()
            };
            (name.to_owned(), entry)
        })
        .collect()
}

/// Which camera the picture routine uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraBackend {
    /// None fitted: picture tasks cannot be configured.
    None,
    /// hal-sim's cameras, through its control socket at `path`.
    Sim,
    /// A Video4Linux2 device at `path` (build with `--features v4l2`).
    V4l2,
}

/// Which camera of the stereo pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraSide {
    /// The left one.
    Left,
    /// The right one.
    Right,
}

/// `[camera]`: the camera the picture routine captures with, and the tilt servo
/// positions of the routine (the servo itself is `sv203.servos.camera_tilt`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Which camera.
    pub backend: CameraBackend,
    /// hal-sim's control socket (relative to `--device-dir`) or the V4L2 device.
    pub path: PathBuf,
    /// Which camera of the pair (hal-sim; a V4L2 device is one camera).
    pub side: CameraSide,
    /// Frame size asked of a V4L2 device, pixels.
    pub width: u32,
    /// Frame size asked of a V4L2 device, pixels.
    pub height: u32,
    /// Tilt servo position that levels the pair with the horizon (hal-sim's
    /// default mount: -20 degrees at 128, 1.411 counts a degree: 156).
    pub horizon_position: u8,
    /// Tilt servo position of the pair's default configuration, driven back to.
    pub rest_position: u8,
    /// Time the tilt servo is given to get there before the capture, ms.
    pub settle_ms: u32,
    /// Each side of the image sent is divided by this (1, 2, 4 or 8).
    pub downscale: u32,
    /// How long a capture may take, ms.
    pub timeout_ms: u32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            backend: CameraBackend::None,
            path: PathBuf::from("/dev/video0"),
            side: CameraSide::Left,
            width: 640,
            height: 480,
            horizon_position: 156,
            rest_position: 128,
            settle_ms: 400,
            downscale: 2,
            timeout_ms: 5_000,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    const ROVER_TOML: &str = include_str!("../../rover.toml");
    const SIM_TOML: &str = include_str!("../../examples/sim.toml");

    fn error_of(extra: &str) -> String {
        match Config::parse(&format!("{SIM_TOML}\n{extra}\n")) {
            Ok(_) => panic!("accepted:\n{extra}"),
            Err(err) => err.to_string(),
        }
    }

    #[test]
    fn the_example_rover_config_documents_the_agent_defaults() {
        let config = Config::parse(ROVER_TOML).expect("valid");
        assert_eq!(config.agent, AgentConfig::default());
        assert_eq!(config.link, LinkConfig::default());
        assert_eq!(config.energy, EnergyConfig::default());
        assert_eq!(config.tasks, default_tasks());
        assert_eq!(config.camera, CameraConfig::default());
    }

    /// The example `/etc/rover-fw/rover.toml` of the deploy kit must start a rover
    /// as it stands: a broken example is the first thing a lab would meet.
    #[test]
    fn the_deploy_example_is_ready_to_run() {
        let text = include_str!("../../deploy/rover.toml");
        let config = Config::parse(text).expect("the deploy example parses and validates");
        assert_eq!(config.camera.backend, CameraBackend::V4l2);
        assert_eq!(
            config.link.key_file.as_deref(),
            Some(std::path::Path::new("/etc/rover-fw/rover1.key"))
        );
        let run = config.validate_for_run();
        if cfg!(feature = "v4l2") {
            assert!(run.is_ok(), "{run:?}");
        } else {
            let e = run.expect_err("V4L2 accepted without the feature");
            assert!(e.to_string().contains("--features v4l2"), "{e}");
        }
    }

    #[test]
    fn host_port_addresses_parse_and_bad_ones_do_not() {
        assert_eq!(parse_host_port("base:7070"), Some(("base".into(), 7070)));
        assert_eq!(parse_host_port("[::1]:1"), Some(("::1".into(), 1)));
        for bad in ["base", "base:0", "base:70000", ":7070", "a b:1", "base:x"] {
            assert_eq!(parse_host_port(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_config_that_cannot_work_names_its_key() {
        let cases = [
            ("[link]\ntcp = \"base\"", "link.tcp"),
            (
                "[link]\ntcp = \"base:1\"\nserial = \"/dev/ttyUSB0\"",
                "`link`",
            ),
            (
                "[link]\ntcp = \"base:1\"\nframing = \"text\"\nkey_file = \"k\"",
                "link.key_file",
            ),
            (
                "[link]\nserial = \"/dev/ttyUSB0\"\nbaud = 9600\nimage_bytes_per_s = 5000",
                "link.image_bytes_per_s",
            ),
            ("[link]\nlink_timeout_s = 0", "link.link_timeout_s"),
            ("[agent]\nname = \"rover 1\"", "agent.name"),
            (
                "[agent]\narrival_tolerance_m = 0.05",
                "agent.arrival_tolerance_m",
            ),
            ("[agent]\nupdate_hz = 100", "agent.update_hz"),
            ("[energy]\nper_metre = -1", "energy.per_metre"),
            (
                "[tasks.DRILL]\nsimulated = true\nrefused = \"no\"",
                "tasks.DRILL",
            ),
            ("[tasks.DRILL]\nenergy = 1", "tasks.DRILL"),
            ("[tasks.DRILL]\nrefused = \"\"", "tasks.DRILL.refused"),
            (
                "[tasks.DRILL]\nsimulated = true\nduration_s = 1e9",
                "tasks.DRILL.duration_s",
            ),
            ("[camera]\ndownscale = 3", "camera.downscale"),
            ("[camera]\nhorizon_position = 0", "camera.horizon_position"),
        ];
        for (extra, key) in cases {
            let err = error_of(extra);
            assert!(err.contains(key), "{extra}: {err}");
        }
    }

    #[test]
    fn run_needs_a_base_station_and_a_camera_for_pictures() {
        let plain = Config::parse(SIM_TOML).expect("valid");
        let err = plain
            .validate_for_run()
            .expect_err("no base station")
            .to_string();
        assert!(err.contains("no base station"), "{err}");
        let text = format!("{SIM_TOML}\n[link]\ntcp = \"127.0.0.1:7070\"\n");
        let err = Config::parse(&text)
            .expect("valid")
            .validate_for_run()
            .expect_err("pictures without a camera")
            .to_string();
        assert!(
            err.contains("tasks.TAKE_PICTURE") && err.contains("camera"),
            "{err}"
        );
        let text = format!("{text}[camera]\nbackend = \"sim\"\npath = \"control.sock\"\n");
        Config::parse(&text)
            .expect("valid")
            .validate_for_run()
            .expect("runs");
    }
}

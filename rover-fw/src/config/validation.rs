//! Validation of a config at load, as tables: every numeric key is one row of
//! (key, value found, values allowed), so a key is spelled once and an error always
//! names it. A row's range may depend on keys checked before it (the cruise speed
//! on the speed levels, the stall travel on the cruise speed), never on a key
//! checked after it: a wrong value is then reported under its own key, not under a
//! key whose range it distorted.
//!
//! Every number must be finite and inside what a rover could have. Many of them
//! size an allocation or a loop (the plan's points, the wheels' agreement window,
//! loop periods, the time limit of a drive, the boards `rover-fw check` asks), so
//! "positive" is never enough: each has a floor and a ceiling.

use std::fmt;
use std::path::Path;

use super::agent::{
    AgentConfig, CameraBackend, CameraConfig, EnergyConfig, LinkConfig, Routine, TaskConfig,
    TaskKind, parse_host_port,
};
use super::devices::{CounterConfig, ImuConfig, ServoLineConfig, servo_address};
use super::nav::NavConfig;
use super::navigation::NavigationConfig;
use super::{Config, ConfigError};
use crate::drivers::gx1::{FAST_BAUD, reply_len};
use crate::drivers::sv203::{ServoAddress, SpeedLevel};
use protocol::Framing;
use protocol::message::{MAX_COMPETENCES, NAME_LEN, REASON_LEN};

/// Baud rates the 3DM-GX1 can run at.
const IMU_BAUDS: &[f64] = &[9600.0, 19_200.0, 38_400.0, 57_600.0, 115_200.0];
/// +1 or -1: an axis mounted the same way or reversed.
const SIGNS: &[f64] = &[1.0, -1.0];
/// Most SV203 boards one line may list: four times the rover's two, and what
/// bounds the time `rover-fw check` spends on a line of silent boards.
pub const MAX_BOARDS: usize = 8;
/// Finest waypoint spacing, metres: a tenth of the thesis's 15 cm. It sizes the
/// plan: a 10 km path at 2 cm is half a million points.
pub const MIN_WAYPOINT_SPACING_M: f64 = 0.02;
/// Slowest cruise speed, m/s (a twentieth of a servo level): it sets a drive's
/// time limit, path length over speed.
pub const MIN_CRUISE_SPEED_MPS: f64 = 0.001;

/// One end of a range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// The end itself is allowed.
    Inclusive(f64),
    /// Only values beyond the end are.
    Exclusive(f64),
}

/// The values a numeric key may take.
#[derive(Debug, Clone, PartialEq)]
pub struct Allowed {
    set: Set,
    /// Where a range that depends on other keys comes from.
    note: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
enum Set {
    Range(Bound, Bound),
    OneOf(&'static [f64]),
}

impl Allowed {
    /// `lo <= v <= hi`.
    pub fn closed(lo: f64, hi: f64) -> Self {
        Self::range(Bound::Inclusive(lo), Bound::Inclusive(hi))
    }

    /// `lo < v <= hi`.
    pub fn above(lo: f64, hi: f64) -> Self {
        Self::range(Bound::Exclusive(lo), Bound::Inclusive(hi))
    }

    /// `lo <= v < hi`.
    pub fn below(lo: f64, hi: f64) -> Self {
        Self::range(Bound::Inclusive(lo), Bound::Exclusive(hi))
    }

    /// `lo < v < hi`.
    pub fn open(lo: f64, hi: f64) -> Self {
        Self::range(Bound::Exclusive(lo), Bound::Exclusive(hi))
    }

    /// One of `values`.
    pub fn one_of(values: &'static [f64]) -> Self {
        Self {
            set: Set::OneOf(values),
            note: None,
        }
    }

    fn range(lo: Bound, hi: Bound) -> Self {
        Self {
            set: Set::Range(lo, hi),
            note: None,
        }
    }

    /// The same values, with where they come from.
    pub fn note(mut self, note: impl Into<String>) -> Self {
        self.note = Some(note.into());
        self
    }

    /// True for a finite `v` in the set.
    pub fn contains(&self, v: f64) -> bool {
        if !v.is_finite() {
            return false;
        }
        match self.set {
            Set::Range(lo, hi) => {
                let above_lo = match lo {
                    Bound::Inclusive(lo) => v >= lo,
                    Bound::Exclusive(lo) => v > lo,
                };
                let below_hi = match hi {
                    Bound::Inclusive(hi) => v <= hi,
                    Bound::Exclusive(hi) => v < hi,
                };
                above_lo && below_hi
            }
            Set::OneOf(values) => values.contains(&v),
        }
    }
}

/// A bound as a reader wants it: 0.06, not the 0.06000000000000001 of
/// `0.5 * 0.08 * 1.5`.
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let rounded = (self.0 * 1e9).round() / 1e9;
        if rounded == 0.0 && self.0 != 0.0 {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{rounded}")
        }
    }
}

impl fmt::Display for Allowed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Bound::{Exclusive as Ex, Inclusive as In};
        match self.set {
            Set::Range(In(lo), In(hi)) => write!(f, "must be from {} to {}", Num(lo), Num(hi)),
            Set::Range(Ex(lo), In(hi)) => {
                write!(f, "must be above {} and at most {}", Num(lo), Num(hi))
            }
            Set::Range(In(lo), Ex(hi)) => {
                write!(f, "must be at least {} and below {}", Num(lo), Num(hi))
            }
            Set::Range(Ex(lo), Ex(hi)) => {
                write!(f, "must be above {} and below {}", Num(lo), Num(hi))
            }
            Set::OneOf(values) => {
                let values: Vec<String> = values.iter().map(|&v| Num(v).to_string()).collect();
                write!(f, "must be one of {}", values.join(", "))
            }
        }?;
        match &self.note {
            Some(note) => write!(f, " ({note})"),
            None => Ok(()),
        }
    }
}

/// What is wrong with a key's value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Problem {
    /// A number outside the values the key allows.
    #[error("{allowed}, got {value}")]
    Outside {
        /// The value found.
        value: f64,
        /// What the key allows.
        allowed: Allowed,
    },
    /// A list entry repeats an earlier entry of the same list.
    #[error("{value} is listed twice - give each only once")]
    Repeated {
        /// The repeated value.
        value: f64,
    },
    /// A list has too few or too many entries.
    #[error("must list {min} to {max} entries, got {len}")]
    Entries {
        /// Entries found.
        len: usize,
        /// Fewest allowed.
        min: usize,
        /// Most allowed.
        max: usize,
    },
    /// A device path is empty.
    #[error("is empty - give the device path")]
    EmptyPath,
    /// A servo function is mapped to board 0, which addresses every board.
    #[error("board 0 addresses every board; give the board's own id (1-255)")]
    BroadcastBoard,
    /// A servo function is mapped to a servo the boards do not have.
    #[error("servo {0} is not 1-8")]
    NoSuchServo(u8),
    /// A servo function is mapped to a board not listed on the line.
    #[error("board {0} is not in sv203.boards")]
    UnlistedBoard(u8),
    /// Two servo functions are mapped to the same servo.
    #[error("{0} is already used by another function")]
    ServoTaken(ServoAddress),
    /// The IMU's stream command is not one that returns data.
    #[error("0x{0:02x} is not a data command")]
    NotADataCommand(u8),
    /// The driver can only switch a unit to 115200 baud.
    #[error("the driver can only switch a unit to 115200: set imu.baud = 115200")]
    SwitchNeedsFastBaud,
    /// A name carried on the link is empty, too long or has other characters.
    #[error(
        "{0:?} must be 1 to {NAME_LEN} characters of A-Z, a-z, 0-9, '_' and '-' (it is carried on the link)"
    )]
    BadName(String),
    /// A list carried on the link has more entries than a message holds.
    #[error("lists {len} entries; a Hello carries at most {max}")]
    TooMany {
        /// Entries found.
        len: usize,
        /// Most allowed.
        max: usize,
    },
    /// The base station's TCP address is not `host:port`.
    #[error("{0:?} is not host:port (a port from 1 to 65535; an IPv6 host in brackets)")]
    BadAddress(String),
    /// Both a TCP address and a serial radio are given.
    #[error("give either link.tcp or link.serial, not both")]
    TwoEndpoints,
    /// `run` needs a base station and none is given.
    #[error("no base station: give tcp = \"host:port\" or serial = \"/dev/ttyUSB0\" (with baud)")]
    NoEndpoint,
    /// The text framing has no signatures.
    #[error("the text framing cannot carry signatures: use framing = \"binary\" or drop key_file")]
    SigningNeedsBinary,
    /// A task entry gives none or several of its kinds.
    #[error(
        "give exactly one of routine = \"take_picture\", simulated = true or refused = \"reason\""
    )]
    TaskKind,
    /// A refusal needs a reason the executive can show.
    #[error("the refusal reason must be 1 to {REASON_LEN} characters")]
    BadReason,
    /// A picture task with no camera.
    #[error("the take_picture routine needs a camera: set camera.backend = \"sim\" or \"v4l2\"")]
    NeedsCamera,
    /// The V4L2 camera backend is not built in.
    #[error("this rover-fw was built without V4L2 support: build it with `--features v4l2`")]
    NoV4l2,
}

/// One numeric key: its name, the value found, the values allowed, and the
/// earlier entries of its list it must differ from (empty for a plain key).
struct Row {
    key: String,
    value: f64,
    allowed: Allowed,
    distinct_from: Vec<f64>,
}

fn row(key: impl Into<String>, value: impl Into<f64>, allowed: Allowed) -> Row {
    Row {
        key: key.into(),
        value: value.into(),
        allowed,
        distinct_from: Vec::new(),
    }
}

/// Whether the entries of a list must all differ.
#[derive(Clone, Copy, PartialEq)]
enum Entries {
    Any,
    Distinct,
}

/// Rows for the entries `key[i]` of a list.
fn list_rows<T: Copy + Into<f64>>(
    key: &str,
    values: &[T],
    allowed: &Allowed,
    entries: Entries,
) -> Vec<Row> {
    let values: Vec<f64> = values.iter().map(|&v| v.into()).collect();
    values
        .iter()
        .enumerate()
        .map(|(i, &value)| Row {
            key: format!("{key}[{i}]"),
            value,
            allowed: allowed.clone(),
            distinct_from: match entries {
                Entries::Any => Vec::new(),
                Entries::Distinct => values[..i].to_vec(),
            },
        })
        .collect()
}

fn invalid(key: impl Into<String>, problem: Problem) -> ConfigError {
    ConfigError::Invalid {
        key: key.into(),
        problem,
    }
}

/// Checks `rows` in order; the first wrong value is the error.
fn check(rows: Vec<Row>) -> Result<(), ConfigError> {
    for row in rows {
        if !row.allowed.contains(row.value) {
            return Err(invalid(
                row.key,
                Problem::Outside {
                    value: row.value,
                    allowed: row.allowed,
                },
            ));
        }
        if row.distinct_from.contains(&row.value) {
            return Err(invalid(row.key, Problem::Repeated { value: row.value }));
        }
    }
    Ok(())
}

fn check_path(key: &str, path: &Path) -> Result<(), ConfigError> {
    if path.as_os_str().is_empty() {
        return Err(invalid(key, Problem::EmptyPath));
    }
    Ok(())
}

impl Config {
    /// Checks every value against what the hardware accepts and a rover could
    /// have; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sv203.validate()?;
        self.imu.validate()?;
        self.counter.validate()?;
        check(nav_rows(&self.nav, self.speed_level_cap()))?;
        self.agent.validate(self.nav.goal.reach_radius_m)?;
        self.link.validate()?;
        self.energy.validate()?;
        validate_tasks(&self.tasks)?;
        self.camera.validate()?;
        check(navigation_rows(
            &self.navigation,
            self.nav.goal.cruise_speed_mps,
        ))?;
        if let Some(model) = &self.navigation.model {
            check_path("navigation.model", model)?;
        }
        if let Some(path) = &self.navigation.cameras.right_path {
            check_path("navigation.cameras.right_path", path)?;
        }
        Ok(())
    }

    /// What `rover-fw run` needs beyond a valid config: a base station to call,
    /// and a camera for every task that takes pictures.
    pub fn validate_for_run(&self) -> Result<(), ConfigError> {
        if self.link.endpoint().is_none() {
            return Err(invalid("link", Problem::NoEndpoint));
        }
        for (name, task) in &self.tasks {
            let pictures = task.kind() == Some(TaskKind::Routine(Routine::TakePicture));
            if pictures && self.camera.backend == CameraBackend::None {
                return Err(invalid(
                    format!("tasks.{name}.routine"),
                    Problem::NeedsCamera,
                ));
            }
        }
        if self.camera.backend == CameraBackend::V4l2 && !cfg!(feature = "v4l2") {
            return Err(invalid("camera.backend", Problem::NoV4l2));
        }
        Ok(())
    }

    /// The speed controller must stay within the levels the servo adapter lets
    /// through, or the first fast command fails mid-drive and stops the rover.
    fn speed_level_cap(&self) -> Allowed {
        let safe = self.sv203.max_safe_level;
        if self.sv203.allow_unsafe_speed {
            return Allowed::closed(1.0, f64::from(SpeedLevel::MAX));
        }
        Allowed::closed(1.0, f64::from(safe)).note(format!(
            "sv203.max_safe_level = {safe}: the servo boards refuse faster levels \
             unless sv203.allow_unsafe_speed = true"
        ))
    }
}

impl NavConfig {
    /// Checks every `[nav]` value on its own (with the servos' ten levels as the
    /// speed limit); the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(nav_rows(
            self,
            Allowed::closed(1.0, f64::from(SpeedLevel::MAX)),
        ))
    }
}

impl ServoLineConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_path("sv203.path", &self.path)?;
        let count = self.boards.len();
        if !(1..=MAX_BOARDS).contains(&count) {
            return Err(invalid(
                "sv203.boards",
                Problem::Entries {
                    len: count,
                    min: 1,
                    max: MAX_BOARDS,
                },
            ));
        }
        let (s, d) = (&self.steering, &self.drive);
        let mut rows = vec![
            row("sv203.baud", self.baud, Allowed::closed(300.0, 115_200.0)),
            row(
                "sv203.line_gap_ms",
                self.line_gap_ms,
                Allowed::closed(0.0, 100.0),
            ),
            row(
                "sv203.read_timeout_ms",
                self.read_timeout_ms,
                Allowed::closed(1.0, 10_000.0),
            ),
            row(
                "sv203.max_safe_level",
                self.max_safe_level,
                Allowed::closed(0.0, f64::from(SpeedLevel::MAX)),
            ),
            row(
                "sv203.line_share",
                self.line_share,
                Allowed::closed(0.05, 1.0),
            ),
            row(
                "sv203.refresh_s",
                self.refresh_s,
                Allowed::closed(0.0, 3600.0),
            ),
            row(
                "sv203.steering.counts_per_degree",
                s.counts_per_degree,
                Allowed::closed(0.1, 10.0),
            ),
            row(
                "sv203.drive.neutral",
                d.neutral,
                Allowed::closed(1.0, 255.0),
            ),
            row(
                "sv203.drive.counts_per_level",
                d.counts_per_level,
                Allowed::closed(1.0, 20.0),
            ),
            row(
                "sv203.drive.dead_band",
                d.dead_band,
                Allowed::closed(0.0, 60.0),
            ),
            row(
                "sv203.drive.level_speed_mps",
                d.level_speed_mps,
                Allowed::closed(0.001, 1.0),
            ),
        ];
        rows.extend(list_rows(
            "sv203.boards",
            &self.boards,
            &Allowed::closed(1.0, 255.0).note("0 addresses every board"),
            Entries::Distinct,
        ));
        rows.extend(list_rows(
            "sv203.steering.neutral",
            &s.neutral,
            &Allowed::closed(1.0, 255.0),
            Entries::Any,
        ));
        check(rows)?;
        self.validate_servo_map()
    }

    /// Every function on a servo of a listed board, no servo used twice.
    fn validate_servo_map(&self) -> Result<(), ConfigError> {
        let mut seen = Vec::new();
        for (key, [board, servo]) in self.named_servos() {
            if board == 0 {
                return Err(invalid(key, Problem::BroadcastBoard));
            }
            let Some(address) = servo_address([board, servo]) else {
                return Err(invalid(key, Problem::NoSuchServo(servo)));
            };
            if !self.boards.contains(&board) {
                return Err(invalid(key, Problem::UnlistedBoard(board)));
            }
            if seen.contains(&address) {
                return Err(invalid(key, Problem::ServoTaken(address)));
            }
            seen.push(address);
        }
        Ok(())
    }
}

impl ImuConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_path("imu.path", &self.path)?;
        check(vec![
            row("imu.baud", self.baud, Allowed::one_of(IMU_BAUDS)),
            row(
                "imu.factory_baud",
                self.factory_baud,
                Allowed::one_of(IMU_BAUDS),
            ),
            row(
                "imu.reply_timeout_ms",
                self.reply_timeout_ms,
                Allowed::closed(1.0, 10_000.0),
            ),
            row(
                "imu.bias_timeout_ms",
                self.bias_timeout_ms,
                Allowed::closed(100.0, 120_000.0),
            ),
            row("imu.tick_ms", self.tick_ms, Allowed::closed(0.01, 100.0)),
            row("imu.yaw_sign", self.yaw_sign, Allowed::one_of(SIGNS)),
            // Below one frame no reply could ever be read; far above, noise would
            // hold a read for seconds past the reply timeout.
            row(
                "imu.max_frames_per_read",
                self.max_frames_per_read,
                Allowed::closed(1.0, 1000.0),
            ),
        ])?;
        if self.switch_baud && self.baud != FAST_BAUD {
            return Err(invalid("imu.switch_baud", Problem::SwitchNeedsFastBaud));
        }
        if reply_len(self.stream_command).is_none() {
            return Err(invalid(
                "imu.stream_command",
                Problem::NotADataCommand(self.stream_command),
            ));
        }
        Ok(())
    }
}

impl CounterConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_path("counter.path", &self.path)?;
        let mut rows = vec![
            row(
                "counter.chips",
                self.chips,
                Allowed::one_of(&[1.0, 2.0]).note("AM9513A chips: 5 counters each"),
            ),
            row(
                "counter.base",
                self.base,
                Allowed::closed(0.0, 0x3F8 as f64).note("the ISA I/O range the board decodes"),
            ),
            row(
                "counter.metres_per_count",
                self.metres_per_count,
                Allowed::closed(1e-5, 1.0),
            ),
            row(
                "counter.timeout_ms",
                self.timeout_ms,
                Allowed::closed(1.0, 10_000.0),
            ),
            // Zero would drop every count a moving wheel gives; 65535 accepts
            // every difference.
            row(
                "counter.max_counts_per_sample",
                self.max_counts_per_sample,
                Allowed::closed(1.0, 65_535.0),
            ),
        ];
        // After counter.chips: the counters fitted are 1 to 5 per chip.
        let fitted = Allowed::closed(1.0, 5.0 * f64::from(self.chips))
            .note("the counters fitted on counter.chips");
        rows.extend(list_rows(
            "counter.wheels",
            &self.wheels,
            &fitted,
            Entries::Distinct,
        ));
        check(rows)
    }
}

/// A name the link carries (agent id, competence, task type).
fn check_name(key: &str, name: &str) -> Result<(), ConfigError> {
    let plain = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if name.is_empty() || name.len() > NAME_LEN || !name.chars().all(plain) {
        return Err(invalid(key, Problem::BadName(name.to_owned())));
    }
    Ok(())
}

impl AgentConfig {
    fn validate(&self, reach_radius_m: f64) -> Result<(), ConfigError> {
        check_name("agent.name", &self.name)?;
        if self.competences.len() > MAX_COMPETENCES {
            return Err(invalid(
                "agent.competences",
                Problem::TooMany {
                    len: self.competences.len(),
                    max: MAX_COMPETENCES,
                },
            ));
        }
        for (i, competence) in self.competences.iter().enumerate() {
            check_name(&format!("agent.competences[{i}]"), competence)?;
        }
        let field = Allowed::closed(-1e5, 1e5).note("metres in the mission frame");
        let mut rows = list_rows("agent.start", &self.start, &field, Entries::Any);
        rows.extend([
            row(
                "agent.start_heading_rad",
                self.start_heading_rad,
                Allowed::closed(-10.0, 10.0),
            ),
            row(
                "agent.update_hz",
                self.update_hz,
                Allowed::closed(0.5, 30.0),
            ),
            // Goal management stops once within its reach radius: a tighter
            // tolerance would leave the rover stopped short, never arriving.
            row(
                "agent.arrival_tolerance_m",
                self.arrival_tolerance_m,
                Allowed::closed(reach_radius_m, 10.0).note("at least nav.goal.reach_radius_m"),
            ),
        ]);
        check(rows)
    }
}

/// Serial baud rates a radio modem may run at.
const LINK_BAUD: (f64, f64) = (300.0, 4_000_000.0);

impl LinkConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.tcp.is_some() && self.serial.is_some() {
            return Err(invalid("link", Problem::TwoEndpoints));
        }
        if let Some(text) = &self.tcp
            && parse_host_port(text).is_none()
        {
            return Err(invalid("link.tcp", Problem::BadAddress(text.clone())));
        }
        if let Some(path) = &self.serial {
            check_path("link.serial", path)?;
        }
        if self.key_file.is_some() && self.framing == Framing::Text {
            return Err(invalid("link.key_file", Problem::SigningNeedsBinary));
        }
        // A serial radio carries a tenth of its baud rate in bytes (8N1).
        let image_rate = match self.serial {
            Some(_) => Allowed::closed(64.0, f64::from(self.baud) / 10.0)
                .note("at most the radio's byte rate, link.baud / 10"),
            None => Allowed::closed(64.0, 1e8),
        };
        check(vec![
            row(
                "link.baud",
                self.baud,
                Allowed::closed(LINK_BAUD.0, LINK_BAUD.1),
            ),
            row(
                "link.link_timeout_s",
                self.link_timeout_s,
                Allowed::closed(0.1, 60.0),
            ),
            row("link.retry_s", self.retry_s, Allowed::closed(0.05, 60.0)),
            row(
                "link.silent_reconnect_s",
                self.silent_reconnect_s,
                Allowed::closed(self.link_timeout_s, 3600.0).note("at least link.link_timeout_s"),
            ),
            row("link.image_bytes_per_s", self.image_bytes_per_s, image_rate),
        ])
    }
}

impl EnergyConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check(vec![
            row("energy.initial", self.initial, Allowed::closed(0.0, 1e9)),
            row(
                "energy.per_metre",
                self.per_metre,
                Allowed::closed(0.0, 1e6),
            ),
            row(
                "energy.per_second",
                self.per_second,
                Allowed::closed(0.0, 1e6),
            ),
        ])
    }
}

fn validate_tasks(
    tasks: &std::collections::BTreeMap<String, TaskConfig>,
) -> Result<(), ConfigError> {
    for (name, task) in tasks {
        let key = |field: &str| format!("tasks.{name}.{field}");
        check_name(&format!("tasks.{name}"), name)?;
        match task.kind() {
            None => return Err(invalid(format!("tasks.{name}"), Problem::TaskKind)),
            Some(TaskKind::Refused(reason)) if reason.is_empty() || reason.len() > REASON_LEN => {
                return Err(invalid(key("refused"), Problem::BadReason));
            }
            Some(_) => {}
        }
        check(vec![
            row(
                key("duration_s"),
                task.duration_s,
                Allowed::closed(0.0, 3600.0),
            ),
            row(key("energy"), task.energy, Allowed::closed(0.0, 1e6)),
        ])?;
    }
    Ok(())
}

/// Downscale factors the picture routine knows.
const DOWNSCALES: &[f64] = &[1.0, 2.0, 4.0, 8.0];

impl CameraConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.backend != CameraBackend::None {
            check_path("camera.path", &self.path)?;
        }
        check(vec![
            row("camera.width", self.width, Allowed::closed(16.0, 4096.0)),
            row("camera.height", self.height, Allowed::closed(16.0, 4096.0)),
            row(
                "camera.horizon_position",
                self.horizon_position,
                Allowed::closed(1.0, 255.0).note("0 switches the servo's pulses off"),
            ),
            row(
                "camera.rest_position",
                self.rest_position,
                Allowed::closed(1.0, 255.0).note("0 switches the servo's pulses off"),
            ),
            row(
                "camera.settle_ms",
                self.settle_ms,
                Allowed::closed(0.0, 10_000.0),
            ),
            row(
                "camera.downscale",
                self.downscale,
                Allowed::one_of(DOWNSCALES),
            ),
            row(
                "camera.timeout_ms",
                self.timeout_ms,
                Allowed::closed(100.0, 60_000.0),
            ),
        ])
    }
}

/// Every `[navigation]` row; `cruise_mps` (nav.goal.cruise_speed_mps) caps the
/// loop's own speeds.
fn navigation_rows(n: &NavigationConfig, cruise_mps: f64) -> Vec<Row> {
    let c = &n.cameras;
    let speed = || Allowed::above(0.0, cruise_mps).note("at most nav.goal.cruise_speed_mps");
    let servo = || Allowed::closed(1.0, 255.0).note("0 switches the servo's pulses off");
    vec![
        row("navigation.rate_hz", n.rate_hz, Allowed::closed(0.5, 10.0)),
        row(
            "navigation.margin_cells",
            n.margin_cells,
            Allowed::closed(0.0, 40.0),
        ),
        row("navigation.cell_m", n.cell_m, Allowed::closed(0.01, 0.5)),
        row(
            "navigation.plan_time_limit_ms",
            n.plan_time_limit_ms,
            Allowed::closed(5.0, 5_000.0),
        ),
        row(
            "navigation.detour_m",
            n.detour_m,
            Allowed::closed(0.2, 20.0),
        ),
        row(
            "navigation.max_range_m",
            n.max_range_m,
            Allowed::closed(0.3, 20.0),
        ),
        row(
            "navigation.run_decay",
            n.run_decay,
            Allowed::closed(0.0, 1.0),
        ),
        row(
            "navigation.run_floor",
            n.run_floor,
            Allowed::closed(0.0, 1.0),
        ),
        row("navigation.unknown_speed_mps", n.unknown_speed_mps, speed()),
        row("navigation.slow_speed_mps", n.slow_speed_mps, speed()),
        row(
            "navigation.give_up_cycles",
            n.give_up_cycles,
            Allowed::closed(1.0, 100.0),
        ),
        row("navigation.pan_position", n.pan_position, servo()),
        row("navigation.tilt_position", n.tilt_position, servo()),
        row(
            "navigation.cameras.height_m",
            c.height_m,
            Allowed::closed(0.05, 5.0),
        ),
        row(
            "navigation.cameras.forward_m",
            c.forward_m,
            Allowed::closed(-2.0, 2.0),
        ),
        row(
            "navigation.cameras.baseline_m",
            c.baseline_m,
            Allowed::closed(0.0, 2.0),
        ),
        row(
            "navigation.cameras.focal_px",
            c.focal_px,
            Allowed::closed(10.0, 20_000.0),
        ),
        row(
            "navigation.cameras.tilt_neutral_deg",
            c.tilt_neutral_deg,
            Allowed::closed(-90.0, 30.0),
        ),
        row(
            "navigation.cameras.counts_per_degree",
            c.counts_per_degree,
            Allowed::closed(0.1, 20.0),
        ),
    ]
}

/// Every `[nav]` row, in an order where a range only uses keys above it;
/// `max_level` is what `nav.speed.max_level` may be.
fn nav_rows(n: &NavConfig, max_level: Allowed) -> Vec<Row> {
    let (h, o, g, p, s, q) = (
        &n.heading,
        &n.odometry,
        &n.geometry,
        &n.position,
        &n.speed,
        &n.goal,
    );
    let rate = || Allowed::closed(1.0, 1000.0);
    let nu = || Allowed::below(0.0, 1.0);
    let top_speed = f64::from(s.max_level) * s.mps_per_level;
    let cruise_travel = q.cruise_speed_mps * o.stall_after_s;
    vec![
        row("nav.localisation_hz", n.localisation_hz, rate()),
        row("nav.goal_hz", n.goal_hz, rate()),
        row("nav.control_hz", n.control_hz, rate()),
        row(
            "nav.failsafe_after_errors",
            n.failsafe_after_errors,
            Allowed::closed(1.0, 1000.0),
        ),
        row(
            "nav.overrun_limit_s",
            n.overrun_limit_s,
            Allowed::closed(0.1, 600.0),
        ),
        row("nav.heading.rate_filter_nu", h.rate_filter_nu, nu()),
        row(
            "nav.heading.rate_filter_reference_hz",
            h.rate_filter_reference_hz,
            rate(),
        ),
        row(
            "nav.heading.imu_yaw_sign",
            h.imu_yaw_sign,
            Allowed::one_of(SIGNS),
        ),
        row(
            "nav.heading.gyro_bias_rps",
            h.gyro_bias_rps,
            Allowed::open(-1.0, 1.0),
        ),
        row(
            "nav.heading.bias_calibration_s",
            h.bias_calibration_s,
            Allowed::closed(0.0, 60.0),
        ),
        row(
            "nav.geometry.axle_spacing_m",
            g.axle_spacing_m,
            Allowed::above(0.0, 10.0),
        ),
        row("nav.geometry.track_m", g.track_m, Allowed::above(0.0, 10.0)),
        row(
            "nav.geometry.min_turn_radius_m",
            g.min_turn_radius_m,
            Allowed::above(g.track_m / 2.0, 100.0).note("half of nav.geometry.track_m"),
        ),
        row(
            "nav.position.max_search_radius_m",
            p.max_search_radius_m,
            Allowed::above(g.min_turn_radius_m, 1000.0).note("nav.geometry.min_turn_radius_m"),
        ),
        row(
            "nav.position.bisection_iterations",
            p.bisection_iterations,
            Allowed::closed(1.0, 60.0),
        ),
        row(
            "nav.position.approach_margin",
            p.approach_margin,
            Allowed::closed(1.0, 3.0),
        ),
        row("nav.speed.filter_nu", s.filter_nu, nu()),
        row(
            "nav.speed.filter_reference_hz",
            s.filter_reference_hz,
            rate(),
        ),
        row(
            "nav.speed.kp_levels_per_mps",
            s.kp_levels_per_mps,
            Allowed::above(0.0, 1000.0),
        ),
        row("nav.speed.max_level", s.max_level, max_level),
        row(
            "nav.speed.mps_per_level",
            s.mps_per_level,
            Allowed::above(0.0, 1.0),
        ),
        row(
            "nav.speed.start_hold_max_s",
            s.start_hold_max_s,
            Allowed::closed(0.0, 30.0),
        ),
        row(
            "nav.goal.reach_radius_m",
            q.reach_radius_m,
            Allowed::above(0.0, 10.0),
        ),
        row(
            "nav.goal.waypoint_spacing_m",
            q.waypoint_spacing_m,
            Allowed::closed(MIN_WAYPOINT_SPACING_M, 5.0),
        ),
        row(
            "nav.goal.lookahead_m",
            q.lookahead_m,
            Allowed::closed(0.0, 10.0),
        ),
        row(
            "nav.goal.cruise_speed_mps",
            q.cruise_speed_mps,
            Allowed::closed(MIN_CRUISE_SPEED_MPS, top_speed)
                .note("at most nav.speed.max_level * nav.speed.mps_per_level"),
        ),
        row(
            "nav.odometry.metres_per_count",
            o.metres_per_count,
            Allowed::closed(1e-5, 1.0),
        ),
        row(
            "nav.odometry.agreement_window_s",
            o.agreement_window_s,
            Allowed::above(0.0, 10.0),
        ),
        row(
            "nav.odometry.disagreement_abs_m",
            o.disagreement_abs_m,
            Allowed::closed(0.0, 1.0),
        ),
        row(
            "nav.odometry.disagreement_rel",
            o.disagreement_rel,
            Allowed::closed(0.0, 10.0),
        ),
        row(
            "nav.odometry.stall_after_s",
            o.stall_after_s,
            Allowed::above(0.0, 60.0),
        ),
        // Half the travel at cruise speed: a rover driving normally must never
        // look stalled.
        row(
            "nav.odometry.stall_travel_m",
            o.stall_travel_m,
            Allowed::open(0.0, 0.5 * cruise_travel).note(
                "half the travel at nav.goal.cruise_speed_mps over nav.odometry.stall_after_s",
            ),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `[nav]` keys that hold integers, which cannot be NaN or infinite.
    const INTEGER_KEYS: [&str; 3] = [
        "nav.failsafe_after_errors",
        "nav.position.bisection_iterations",
        "nav.speed.max_level",
    ];

    fn nav_keys() -> Vec<String> {
        nav_rows(&NavConfig::default(), Allowed::closed(1.0, 10.0))
            .into_iter()
            .map(|row| row.key)
            .collect()
    }

    #[test]
    fn a_non_finite_or_huge_value_in_any_nav_float_key_is_refused_by_name() {
        for key in nav_keys() {
            if INTEGER_KEYS.contains(&key.as_str()) {
                continue;
            }
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300] {
                let mut config = NavConfig::default();
                *float_slot(&mut config, &key) = bad;
                let err = config.validate().expect_err(&format!("{key} = {bad}"));
                assert!(
                    err.to_string().contains(&format!("`{key}`")),
                    "{key} = {bad}: {err}"
                );
            }
        }
    }

    #[test]
    fn every_nav_row_is_a_key_of_the_file_spelled_once() {
        let sim = include_str!("../../examples/sim.toml");
        let keys = nav_keys();
        for (i, key) in keys.iter().enumerate() {
            assert!(!keys[..i].contains(key), "{key} has two rows");
            // Filled in from `[imu] yaw_sign`, not read from `[nav]`.
            if key == "nav.heading.imu_yaw_sign" {
                continue;
            }
            let (table, name) = key.rsplit_once('.').expect("a dotted key");
            let value = if INTEGER_KEYS.contains(&key.as_str()) {
                "0"
            } else {
                "nan"
            };
            let text = format!("{sim}\n[{table}]\n{name} = {value}\n");
            let err = Config::parse(&text).expect_err(key).to_string();
            assert!(err.contains(&format!("`{key}`")), "{key}: {err}");
        }
    }

    #[test]
    fn a_bound_derived_from_other_keys_reads_as_a_short_number() {
        let allowed = Allowed::open(0.0, 0.5 * 0.08 * 1.5);
        assert_eq!(allowed.to_string(), "must be above 0 and below 0.06");
        assert_eq!(
            Allowed::closed(1e-12, 1.0).to_string(),
            "must be from 1e-12 to 1"
        );
    }

    /// The field behind a float key of [`nav_rows`], to set it in a test.
    fn float_slot<'a>(n: &'a mut NavConfig, key: &str) -> &'a mut f64 {
        match key {
            "nav.localisation_hz" => &mut n.localisation_hz,
            "nav.goal_hz" => &mut n.goal_hz,
            "nav.control_hz" => &mut n.control_hz,
            "nav.overrun_limit_s" => &mut n.overrun_limit_s,
            "nav.heading.rate_filter_nu" => &mut n.heading.rate_filter_nu,
            "nav.heading.rate_filter_reference_hz" => &mut n.heading.rate_filter_reference_hz,
            "nav.heading.imu_yaw_sign" => &mut n.heading.imu_yaw_sign,
            "nav.heading.gyro_bias_rps" => &mut n.heading.gyro_bias_rps,
            "nav.heading.bias_calibration_s" => &mut n.heading.bias_calibration_s,
            "nav.geometry.axle_spacing_m" => &mut n.geometry.axle_spacing_m,
            "nav.geometry.track_m" => &mut n.geometry.track_m,
            "nav.geometry.min_turn_radius_m" => &mut n.geometry.min_turn_radius_m,
            "nav.position.max_search_radius_m" => &mut n.position.max_search_radius_m,
            "nav.position.approach_margin" => &mut n.position.approach_margin,
            "nav.speed.filter_nu" => &mut n.speed.filter_nu,
            "nav.speed.filter_reference_hz" => &mut n.speed.filter_reference_hz,
            "nav.speed.kp_levels_per_mps" => &mut n.speed.kp_levels_per_mps,
            "nav.speed.mps_per_level" => &mut n.speed.mps_per_level,
            "nav.speed.start_hold_max_s" => &mut n.speed.start_hold_max_s,
            "nav.goal.reach_radius_m" => &mut n.goal.reach_radius_m,
            "nav.goal.waypoint_spacing_m" => &mut n.goal.waypoint_spacing_m,
            "nav.goal.lookahead_m" => &mut n.goal.lookahead_m,
            "nav.goal.cruise_speed_mps" => &mut n.goal.cruise_speed_mps,
            "nav.odometry.metres_per_count" => &mut n.odometry.metres_per_count,
            "nav.odometry.agreement_window_s" => &mut n.odometry.agreement_window_s,
            "nav.odometry.disagreement_abs_m" => &mut n.odometry.disagreement_abs_m,
            "nav.odometry.disagreement_rel" => &mut n.odometry.disagreement_rel,
            "nav.odometry.stall_after_s" => &mut n.odometry.stall_after_s,
            "nav.odometry.stall_travel_m" => &mut n.odometry.stall_travel_m,
            other => panic!("no slot for {other}: add it here"),
        }
    }
}

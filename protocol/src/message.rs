//! The messages of the agent link, both directions (`spec/protocol.md`, "Messages").
//!
//! Plain serde types with fixed-width integers and heapless containers, so the same
//! types compile for the rover (no allocator) and the base station. The thesis's
//! message ids are noted on each variant; they are the type numbers of the legacy text
//! framing.

use heapless::{String, Vec};
use serde::{Deserialize, Serialize};

use crate::session::{Handshake, Nonce, SessionId, SessionMessage};

/// Longest agent, task-type, competence or help-type name carried on the link.
pub const NAME_LEN: usize = 24;
/// Most competences one agent can announce in its `Hello`.
pub const MAX_COMPETENCES: usize = 8;
/// Most planned actions one `Schedule` message carries.
pub const MAX_SCHEDULE: usize = 16;
/// Longest failure reason a `TaskCompletion` carries.
pub const REASON_LEN: usize = 64;
/// Image bytes per `ImageChunk`, chosen so a signed chunk stays well inside a frame.
pub const IMAGE_CHUNK_LEN: usize = 256;

/// A short upper-case or identifier-like name: agent id, task type, competence.
pub type Name = String<NAME_LEN>;

/// What the executive sends to an agent.
// Fixed-size by design: the rover has no allocator to box the large variants.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToAgent {
    /// [0] Travel to a goal, metres in the mission frame.
    Goto {
        /// Goal x, m.
        x: f32,
        /// Goal y, m.
        y: f32,
    },
    /// [1] Execute a task at the current position.
    Execute {
        /// Task type name, e.g. `TAKE_PICTURE`.
        task_type: Name,
        /// Task number within the mission.
        task: u32,
    },
    /// [3] Stop moving and hold.
    Stop,
    /// Ask an astronaut to accept or refuse a task's result.
    ApprovalRequest {
        /// Task whose result needs approval.
        task: u32,
        /// Image (as sent in `ImageChunk`s) that shows the result.
        image: u32,
    },
    /// This agent's planned actions, as the astronaut's screen lists them.
    Schedule {
        /// Planned actions in start order; at most [`MAX_SCHEDULE`].
        actions: Vec<ScheduledAction, MAX_SCHEDULE>,
    },
    /// Executive clock, so an agent notices when the link is gone.
    Heartbeat {
        /// Executive time since mission start, ms.
        time_ms: u64,
    },
    /// The answer to a signed `Hello`: the session the agent's frames are signed in
    /// from now on (`spec/protocol.md`, "Sessions"). Binary framing only.
    Welcome {
        /// The nonce of the Hello being answered.
        agent_nonce: Nonce,
        /// The executive's fresh nonce.
        executive_nonce: Nonce,
    },
}

/// What an agent sends to the executive.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ToExecutive {
    /// [0] Current state; at 30 Hz from a rover, at least 1 Hz from an astronaut.
    Update(Update),
    /// [1] A task finished, well or badly.
    TaskCompletion {
        /// Task type name.
        task_type: Name,
        /// Task number within the mission.
        task: u32,
        /// Success, or failure with a reason.
        outcome: Outcome,
    },
    /// The agent reached the goal of its last `Goto` (explicit arrival report).
    Arrived {
        /// Position on arrival, m.
        x: f32,
        /// Position on arrival, m.
        y: f32,
    },
    /// [4] One chunk of an image (see [`crate::image`]).
    Image(ImageChunk),
    /// [5] An astronaut's answer to an approval request.
    Answer {
        /// Task the answer is about.
        task: u32,
        /// True when the result is accepted.
        yes: bool,
    },
    /// The first message on a link: who is speaking.
    Hello(Hello),
}

/// An agent's state report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Update {
    /// Position x, m.
    pub x: f32,
    /// Position y, m.
    pub y: f32,
    /// Heading, rad, counter-clockwise from +x.
    pub heading: f32,
    /// Ground speed, m/s.
    pub speed: f32,
    /// Energy left, energy units.
    pub energy: f32,
    /// Present for astronauts only.
    pub astronaut: Option<AstronautStatus>,
}

/// The fields an astronaut's update adds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AstronautStatus {
    /// The astronaut has left the plan.
    pub disabled: bool,
    /// Help is requested; `help` says what kind.
    pub require_help: bool,
    /// Kind of help; `None` when no help is requested.
    pub help: Option<HelpType>,
}

/// What an astronaut asks for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum HelpType {
    /// A life-support emergency: the nearest life-support agent must come.
    Emergency,
    /// A tool: an agent with this competence must come.
    Competence(Name),
}

/// How a task ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Outcome {
    /// The task was done.
    Success,
    /// The task failed, with a reason for the operator.
    Failure(String<REASON_LEN>),
}

/// The kind of agent announcing itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AgentKind {
    /// A rover.
    Rover,
    /// An astronaut's interface.
    Astronaut,
}

/// The first message on every link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// Agent id as the mission names it.
    pub name: Name,
    /// Rover or astronaut.
    pub kind: AgentKind,
    /// What the agent can do.
    pub competences: Vec<Name, MAX_COMPETENCES>,
    /// The protocol version the agent speaks.
    pub protocol_version: u8,
    /// The agent's fresh nonce on a signed link; `None` on an unsigned one.
    pub nonce: Option<Nonce>,
}

/// One chunk of an image in transfer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageChunk {
    /// Image id, unique per sender while it is in flight.
    pub image: u32,
    /// Chunk index, from 0.
    pub index: u16,
    /// Number of chunks in the image.
    pub count: u16,
    /// Total image length in bytes.
    pub total_len: u32,
    /// This chunk's bytes; every chunk but the last is full.
    pub data: Vec<u8, IMAGE_CHUNK_LEN>,
}

/// The kind of a planned action, as the planner names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionKind {
    /// Travel.
    Goto,
    /// Execute a task alone.
    Execute,
    /// Execute a task with a coalition.
    Cooperate,
    /// Go to an astronaut in need.
    Rescue,
}

/// One planned action in a [`ToAgent::Schedule`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScheduledAction {
    /// What the action is.
    pub kind: ActionKind,
    /// Task number for execute/cooperate actions.
    pub task: Option<u32>,
    /// Where the action takes place, m.
    pub x: f32,
    /// Where the action takes place, m.
    pub y: f32,
    /// Expected start, s from mission start.
    pub start_s: f32,
    /// Expected end, s from mission start.
    pub end_s: f32,
}

impl ActionKind {
    /// The upper-case name used by the text framing.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Goto => "GOTO",
            Self::Execute => "EXECUTE",
            Self::Cooperate => "COOPERATE",
            Self::Rescue => "RESCUE",
        }
    }

    /// Parses the upper-case name used by the text framing.
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Goto, Self::Execute, Self::Cooperate, Self::Rescue]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

impl AgentKind {
    /// The upper-case name used by the text framing.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Rover => "ROVER",
            Self::Astronaut => "ASTRONAUT",
        }
    }

    /// Parses the upper-case name used by the text framing.
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Rover, Self::Astronaut]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

/// A message whose real numbers are all finite. The binary framing carries any
/// IEEE value; a NaN or infinite position, time or energy is garbage on the wire, so
/// decoders drop such a frame as undecodable (the text framing cannot even spell one).
pub trait FiniteValues {
    /// Whether every real number in the message is finite.
    fn is_finite(&self) -> bool;
}

fn all_finite(values: &[f32]) -> bool {
    values.iter().all(|v| v.is_finite())
}

impl FiniteValues for ToAgent {
    fn is_finite(&self) -> bool {
        match self {
            Self::Goto { x, y } => all_finite(&[*x, *y]),
            Self::Schedule { actions } => actions
                .iter()
                .all(|a| all_finite(&[a.x, a.y, a.start_s, a.end_s])),
            Self::Execute { .. }
            | Self::Stop
            | Self::ApprovalRequest { .. }
            | Self::Heartbeat { .. }
            | Self::Welcome { .. } => true,
        }
    }
}

impl FiniteValues for ToExecutive {
    fn is_finite(&self) -> bool {
        match self {
            Self::Update(u) => all_finite(&[u.x, u.y, u.heading, u.speed, u.energy]),
            Self::Arrived { x, y } => all_finite(&[*x, *y]),
            Self::TaskCompletion { .. } | Self::Image(_) | Self::Answer { .. } | Self::Hello(_) => {
                true
            }
        }
    }
}

impl SessionMessage for ToAgent {
    fn handshake(&self) -> Handshake {
        match self {
            Self::Welcome {
                agent_nonce,
                executive_nonce,
            } => Handshake::Welcome(SessionId {
                agent: *agent_nonce,
                executive: *executive_nonce,
            }),
            _ => Handshake::None,
        }
    }
}

impl SessionMessage for ToExecutive {
    fn handshake(&self) -> Handshake {
        match self {
            Self::Hello(h) => Handshake::Hello(h.nonce),
            _ => Handshake::None,
        }
    }
}

/// Makes a [`Name`] from a string that fits, or `None` when it is too long.
pub fn name(s: &str) -> Option<Name> {
    let mut out = Name::new();
    out.push_str(s).ok()?;
    Some(out)
}

//! The text forms of both directions' messages (table in the parent module).

use heapless::Vec;

use crate::frame::EncodeError;
use crate::message::{
    ActionKind, AgentKind, AstronautStatus, Hello, HelpType, ImageChunk, Outcome, ScheduledAction,
    ToAgent, ToExecutive, Update,
};

use super::fields::Reader;
use super::{Fields, TextMessage};

const EMERGENCY: &str = "EMERGENCY";
const NO_HELP: &str = "NONE";
const NO_TASK: &str = "-";
const NO_DATA: &str = "-";

impl TextMessage for ToAgent {
    fn type_id(&self) -> u8 {
        match self {
            Self::Goto { .. } => 0,
            Self::Execute { .. } => 1,
            Self::Stop => 3,
            Self::ApprovalRequest { .. } => 4,
            Self::Schedule { .. } => 5,
            Self::Heartbeat { .. } => 6,
            // Never on a text link: the number is only reserved.
            Self::Welcome { .. } => 7,
        }
    }

    fn write_data(&self, out: &mut Fields<'_>) -> Result<(), EncodeError> {
        match self {
            Self::Goto { x, y } => {
                out.real(*x)?;
                out.real(*y)
            }
            Self::Execute { task_type, task } => {
                out.name(task_type)?;
                out.int(u64::from(*task))
            }
            Self::Stop => Ok(()),
            Self::ApprovalRequest { task, image } => {
                out.int(u64::from(*task))?;
                out.int(u64::from(*image))
            }
            Self::Schedule { actions } => actions.iter().try_for_each(|a| {
                out.word(a.kind.name())?;
                match a.task {
                    Some(t) => out.int(u64::from(t))?,
                    None => out.word(NO_TASK)?,
                }
                out.real(a.x)?;
                out.real(a.y)?;
                out.real(a.start_s)?;
                out.real(a.end_s)
            }),
            Self::Heartbeat { time_ms } => out.int(*time_ms),
            Self::Welcome { .. } => Err(EncodeError::BinaryOnly),
        }
    }

    fn parse(type_id: u8, data: &str) -> Option<Self> {
        let mut r = Reader::new(data);
        let message = match type_id {
            0 => Self::Goto {
                x: r.real()?,
                y: r.real()?,
            },
            1 => Self::Execute {
                task_type: r.name()?,
                task: r.int()?,
            },
            3 => Self::Stop,
            4 => Self::ApprovalRequest {
                task: r.int()?,
                image: r.int()?,
            },
            5 => Self::Schedule {
                actions: parse_schedule(&mut r)?,
            },
            6 => Self::Heartbeat { time_ms: r.int()? },
            _ => return None,
        };
        r.done().then_some(message)
    }
}

fn parse_schedule(
    r: &mut Reader<'_>,
) -> Option<Vec<ScheduledAction, { crate::message::MAX_SCHEDULE }>> {
    let mut actions = Vec::new();
    while !r.done() {
        let kind = ActionKind::from_name(r.word()?)?;
        let task = match r.word()? {
            NO_TASK => None,
            w => Some(Reader::new(w).int()?),
        };
        let action = ScheduledAction {
            kind,
            task,
            x: r.real()?,
            y: r.real()?,
            start_s: r.real()?,
            end_s: r.real()?,
        };
        actions.push(action).ok()?;
    }
    Some(actions)
}

impl TextMessage for ToExecutive {
    fn type_id(&self) -> u8 {
        match self {
            Self::Update(_) => 0,
            Self::TaskCompletion { .. } => 1,
            Self::Arrived { .. } => 2,
            Self::Image(_) => 4,
            Self::Answer { .. } => 5,
            Self::Hello(_) => 6,
        }
    }

    fn write_data(&self, out: &mut Fields<'_>) -> Result<(), EncodeError> {
        match self {
            Self::Update(u) => write_update(u, out),
            Self::TaskCompletion {
                task_type,
                task,
                outcome,
            } => {
                out.name(task_type)?;
                out.int(u64::from(*task))?;
                match outcome {
                    Outcome::Success => out.flag(true),
                    Outcome::Failure(reason) => {
                        out.flag(false)?;
                        out.tail(reason)
                    }
                }
            }
            Self::Arrived { x, y } => {
                out.real(*x)?;
                out.real(*y)
            }
            Self::Image(chunk) => write_image(chunk, out),
            Self::Answer { task, yes } => {
                out.int(u64::from(*task))?;
                out.flag(*yes)
            }
            Self::Hello(h) if h.nonce.is_some() => Err(EncodeError::BinaryOnly),
            Self::Hello(h) => {
                out.name(&h.name)?;
                out.word(h.kind.name())?;
                out.int(u64::from(h.protocol_version))?;
                h.competences.iter().try_for_each(|c| out.name(c))
            }
        }
    }

    fn parse(type_id: u8, data: &str) -> Option<Self> {
        let mut r = Reader::new(data);
        let message = match type_id {
            0 => Self::Update(parse_update(&mut r)?),
            1 => {
                let task_type = r.name()?;
                let task = r.int()?;
                let outcome = if r.flag()? {
                    Outcome::Success
                } else {
                    Outcome::Failure(heapless::String::try_from(r.tail()).ok()?)
                };
                Self::TaskCompletion {
                    task_type,
                    task,
                    outcome,
                }
            }
            2 => Self::Arrived {
                x: r.real()?,
                y: r.real()?,
            },
            4 => Self::Image(parse_image(&mut r)?),
            5 => Self::Answer {
                task: r.int()?,
                yes: r.flag()?,
            },
            6 => {
                let name = r.name()?;
                let kind = AgentKind::from_name(r.word()?)?;
                let protocol_version = r.int()?;
                let mut competences = Vec::new();
                while !r.done() {
                    competences.push(r.name()?).ok()?;
                }
                Self::Hello(Hello {
                    name,
                    kind,
                    competences,
                    protocol_version,
                    nonce: None,
                })
            }
            _ => return None,
        };
        r.done().then_some(message)
    }
}

fn write_update(u: &Update, out: &mut Fields<'_>) -> Result<(), EncodeError> {
    for v in [u.x, u.y, u.heading, u.speed, u.energy] {
        out.real(v)?;
    }
    let Some(a) = &u.astronaut else {
        return Ok(());
    };
    out.flag(a.disabled)?;
    out.flag(a.require_help)?;
    match &a.help {
        None => out.word(NO_HELP),
        Some(HelpType::Emergency) => out.word(EMERGENCY),
        Some(HelpType::Competence(c)) if c == EMERGENCY || c == NO_HELP => {
            Err(EncodeError::BadField)
        }
        Some(HelpType::Competence(c)) => out.name(c),
    }
}

fn parse_update(r: &mut Reader<'_>) -> Option<Update> {
    let mut u = Update {
        x: r.real()?,
        y: r.real()?,
        heading: r.real()?,
        speed: r.real()?,
        energy: r.real()?,
        astronaut: None,
    };
    if !r.done() {
        let disabled = r.flag()?;
        let require_help = r.flag()?;
        let help = match r.word()? {
            NO_HELP => None,
            EMERGENCY => Some(HelpType::Emergency),
            other => Some(HelpType::Competence(
                crate::message::name(other).filter(|n| !n.is_empty())?,
            )),
        };
        u.astronaut = Some(AstronautStatus {
            disabled,
            require_help,
            help,
        });
    }
    Some(u)
}

fn write_image(c: &ImageChunk, out: &mut Fields<'_>) -> Result<(), EncodeError> {
    out.int(u64::from(c.image))?;
    out.int(u64::from(c.index))?;
    out.int(u64::from(c.count))?;
    out.int(u64::from(c.total_len))?;
    if c.data.is_empty() {
        return out.word(NO_DATA);
    }
    let mut hex: heapless::String<{ 2 * crate::message::IMAGE_CHUNK_LEN }> =
        heapless::String::new();
    for b in &c.data {
        for nibble in [b >> 4, b & 0x0F] {
            let digit = char::from_digit(u32::from(nibble), 16).unwrap_or('0');
            hex.push(digit).map_err(|_| EncodeError::TooLong)?;
        }
    }
    out.word(&hex)
}

fn parse_image(r: &mut Reader<'_>) -> Option<ImageChunk> {
    let image = r.int()?;
    let index = r.int()?;
    let count = r.int()?;
    let total_len = r.int()?;
    let hex = r.word()?;
    let mut data = Vec::new();
    if hex != NO_DATA {
        if hex.len() % 2 != 0 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        for pair in hex.as_bytes().chunks(2) {
            let s = core::str::from_utf8(pair).ok()?;
            data.push(u8::from_str_radix(s, 16).ok()?).ok()?;
        }
    }
    Some(ImageChunk {
        image,
        index,
        count,
        total_len,
        data,
    })
}

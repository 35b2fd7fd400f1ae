//! The astronaut's panel (thesis 7.1): Help, Need a tool, Leave plan / Rejoin, Done
//! and the approval dialog, as commands checked here and handed to the executive
//! through [`Interfaces`] as the same messages an astronaut's radio sends.
//!
//! A panel is bound to one astronaut. When the mission gives that astronaut a signing
//! key, its panel needs the astronaut's token: the first 16 bytes, in hex, of
//! HMAC-SHA256 over a fixed label and the astronaut's id, keyed with the astronaut's
//! link key. The token proves knowledge of the key without revealing it, and the
//! demo prints it in the panel's address.

use std::collections::HashMap;

use hmac::{Hmac, Mac};
use protocol::{HelpType, Outcome, ToExecutive};
use serde::Deserialize;
use sha2::Sha256;

use crate::executive::state::{StepKind, TaskStatus};
use crate::executive::{InterfaceError, Interfaces, Snapshot};
use crate::planner::scenario::{AgentKind, Scenario};

/// Bytes of a token before hex encoding.
pub const TOKEN_BYTES: usize = 16;
/// What the token's MAC covers before the astronaut's id.
const TOKEN_LABEL: &[u8] = b"rover-team astronaut panel v1\0";

/// A command from an astronaut's panel, as the page posts it
/// (`{"command": "tool", "competence": "DRILLING"}`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PanelCommand {
    /// Emergency: life support must come (the "Help" button).
    Help,
    /// A rover with this competence must come ("Need a tool").
    Tool {
        /// The competence, one some rover has.
        competence: String,
    },
    /// The help request is over.
    CancelHelp,
    /// The astronaut leaves the plan.
    Leave,
    /// The astronaut is back in the plan.
    Rejoin,
    /// The astronaut's task under way is done.
    Done {
        /// The task the astronaut has finished, by its scenario name.
        task: String,
    },
    /// The answer to an approval request.
    Answer {
        /// The task whose result is answered, by its scenario name.
        task: String,
        /// Accepted or not.
        yes: bool,
    },
}

/// Why a command was refused; each maps to one HTTP status.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PanelError {
    /// The astronaut's panel needs a token and none came.
    #[error("{0}'s panel needs its token - open the address the base station printed")]
    TokenMissing(String),
    /// A token came, but not this astronaut's.
    #[error("that token is not {0}'s")]
    TokenWrong(String),
    /// No astronaut of that name.
    #[error("no astronaut \"{0}\" in this mission")]
    UnknownAstronaut(String),
    /// No task of that id.
    #[error("no task \"{0}\" in this mission")]
    UnknownTask(String),
    /// Not a competence any rover has.
    #[error("no rover has the competence \"{0}\" - ask for one of: {1}")]
    UnknownCompetence(String, String),
    /// The body is not a command.
    #[error("not a panel command: {0}")]
    Malformed(String),
    /// The command does not fit the mission as it stands.
    #[error("{0}")]
    Conflict(String),
    /// The executive did not take it.
    #[error("{0}")]
    Executive(InterfaceError),
}

impl PanelError {
    /// The HTTP status of this refusal.
    pub fn status(&self) -> u16 {
        match self {
            Self::TokenMissing(_) => 401,
            Self::TokenWrong(_) => 403,
            Self::UnknownAstronaut(_) | Self::UnknownTask(_) => 404,
            Self::UnknownCompetence(..) => 422,
            Self::Malformed(_) => 400,
            Self::Conflict(_) => 409,
            Self::Executive(InterfaceError::Busy) => 503,
            Self::Executive(_) => 410,
        }
    }

    /// A short machine-readable name of the refusal.
    pub fn code(&self) -> &'static str {
        match self {
            Self::TokenMissing(_) => "token_missing",
            Self::TokenWrong(_) => "token_wrong",
            Self::UnknownAstronaut(_) => "unknown_astronaut",
            Self::UnknownTask(_) => "unknown_task",
            Self::UnknownCompetence(..) => "unknown_competence",
            Self::Malformed(_) => "malformed",
            Self::Conflict(_) => "conflict",
            Self::Executive(_) => "executive",
        }
    }
}

/// The token of `astronaut`'s panel under the link key `key`, as hex.
pub fn panel_token(key: &[u8; 32], astronaut: &str) -> String {
    let bytes = token_bytes(key, astronaut);
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn token_bytes(key: &[u8; 32], astronaut: &str) -> [u8; TOKEN_BYTES] {
    let Ok(mut mac) = <Hmac<Sha256> as Mac>::new_from_slice(key) else {
        unreachable!("HMAC accepts keys of any length")
    };
    mac.update(TOKEN_LABEL);
    mac.update(astronaut.as_bytes());
    let full = mac.finalize().into_bytes();
    let mut out = [0u8; TOKEN_BYTES];
    out.copy_from_slice(&full[..TOKEN_BYTES]);
    out
}

fn parse_hex_token(text: &str) -> Option<[u8; TOKEN_BYTES]> {
    let text = text.trim();
    if text.len() != 2 * TOKEN_BYTES || !text.is_ascii() {
        return None;
    }
    let mut out = [0u8; TOKEN_BYTES];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(text.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

/// At most the first 32 characters of a name from outside, for an error message.
fn shown(name: &str) -> String {
    name.chars().take(32).collect()
}

/// Compares without stopping at the first difference, so timing says nothing.
fn same(a: &[u8; TOKEN_BYTES], b: &[u8; TOKEN_BYTES]) -> bool {
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Which astronauts a panel may speak for, and their tokens.
#[derive(Debug, Clone)]
pub struct PanelAuth {
    /// Astronauts of the mission; `Some(token)` for those with a key.
    astronauts: HashMap<String, Option<[u8; TOKEN_BYTES]>>,
}

impl PanelAuth {
    /// The astronauts of `scenario`; those in `keys` (astronaut id, link key) need
    /// their token.
    pub fn new(scenario: &Scenario, keys: &[(String, [u8; 32])]) -> Self {
        let astronauts = scenario
            .agents
            .iter()
            .filter(|a| a.kind == AgentKind::Astronaut)
            .map(|a| {
                let token = keys
                    .iter()
                    .find(|(id, _)| *id == a.id)
                    .map(|(_, k)| token_bytes(k, &a.id));
                (a.id.clone(), token)
            })
            .collect();
        Self { astronauts }
    }

    /// Whether `name` is an astronaut of the mission.
    pub fn is_astronaut(&self, name: &str) -> bool {
        self.astronauts.contains_key(name)
    }

    /// Whether `name`'s panel needs a token.
    pub fn needs_token(&self, name: &str) -> bool {
        matches!(self.astronauts.get(name), Some(Some(_)))
    }

    /// Checks that `token` (the `Authorization: Bearer` value) may speak for `name`.
    pub fn check(&self, name: &str, token: Option<&str>) -> Result<(), PanelError> {
        let expected = match self.astronauts.get(name) {
            None => return Err(PanelError::UnknownAstronaut(shown(name))),
            Some(None) => return Ok(()),
            Some(Some(t)) => t,
        };
        let Some(given) = token else {
            return Err(PanelError::TokenMissing(name.into()));
        };
        match parse_hex_token(given) {
            Some(g) if same(&g, expected) => Ok(()),
            _ => Err(PanelError::TokenWrong(name.into())),
        }
    }
}

/// The body as posted: one object, no other keys.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCommand {
    command: String,
    competence: Option<String>,
    task: Option<String>,
    yes: Option<bool>,
}

/// Parses a command body (already bounded in size by the server): `command` names
/// it, and only the keys that command takes may come with it.
pub fn parse_command(body: &[u8]) -> Result<PanelCommand, PanelError> {
    let raw: RawCommand =
        serde_json::from_slice(body).map_err(|e| PanelError::Malformed(e.to_string()))?;
    let bad = |what: &str| Err(PanelError::Malformed(what.to_string()));
    let cmd = match (raw.command.as_str(), raw.competence, raw.task, raw.yes) {
        ("help", None, None, None) => PanelCommand::Help,
        ("cancel_help", None, None, None) => PanelCommand::CancelHelp,
        ("leave", None, None, None) => PanelCommand::Leave,
        ("rejoin", None, None, None) => PanelCommand::Rejoin,
        ("tool", Some(competence), None, None) => PanelCommand::Tool { competence },
        ("done", None, Some(task), None) => PanelCommand::Done { task },
        ("answer", None, Some(task), Some(yes)) => PanelCommand::Answer { task, yes },
        ("help" | "cancel_help" | "leave" | "rejoin", ..) => {
            return bad("this command takes no other keys");
        }
        ("tool", ..) => return bad("tool takes exactly a competence"),
        ("done", ..) => return bad("done takes exactly a task"),
        ("answer", ..) => return bad("answer takes exactly a task and yes (true or false)"),
        _ => {
            return bad(
                "command must be one of help, tool, cancel_help, leave, rejoin, done, answer",
            );
        }
    };
    Ok(cmd)
}

/// Checks `cmd` from `astronaut` against the mission as `snap` shows it and hands it
/// to the executive; returns what was done, for the page.
pub fn apply(
    cmd: &PanelCommand,
    astronaut: &str,
    scenario: &Scenario,
    snap: &Snapshot,
    interfaces: &Interfaces,
) -> Result<String, PanelError> {
    let task_index = |id: &str| {
        scenario
            .tasks
            .iter()
            .position(|t| t.id == id)
            .ok_or_else(|| PanelError::UnknownTask(shown(id)))
    };
    let exec = PanelError::Executive;
    match cmd {
        PanelCommand::Help => {
            interfaces
                .set_flags(astronaut, |f| f.help = Some(HelpType::Emergency))
                .map_err(exec)?;
            Ok("emergency help asked for".into())
        }
        PanelCommand::Tool { competence } => {
            let tools = super::view::rover_tools(scenario);
            let name = tools
                .iter()
                .find(|t| *t == competence)
                .and_then(|t| protocol::name(t))
                .ok_or_else(|| {
                    PanelError::UnknownCompetence(shown(competence), tools.join(", "))
                })?;
            interfaces
                .set_flags(astronaut, |f| f.help = Some(HelpType::Competence(name)))
                .map_err(exec)?;
            Ok(format!("a rover with {competence} asked for"))
        }
        PanelCommand::CancelHelp => {
            interfaces
                .set_flags(astronaut, |f| f.help = None)
                .map_err(exec)?;
            Ok("help request withdrawn".into())
        }
        PanelCommand::Leave => {
            interfaces
                .set_flags(astronaut, |f| f.left = true)
                .map_err(exec)?;
            Ok("left the plan".into())
        }
        PanelCommand::Rejoin => {
            interfaces
                .set_flags(astronaut, |f| f.left = false)
                .map_err(exec)?;
            Ok("back in the plan".into())
        }
        PanelCommand::Done { task } => {
            let k = task_index(task)?;
            let mine = snap.agents.iter().find(|a| a.id == astronaut).is_some_and(|a| {
                matches!(&a.current, Some((s, _)) if matches!(&s.kind, StepKind::Task { task, .. } if *task == k))
            });
            if !mine {
                return Err(PanelError::Conflict(format!(
                    "{task} is not under way for {astronaut}"
                )));
            }
            let task_type = protocol::name(&scenario.tasks[k].kind).unwrap_or_default();
            let message = ToExecutive::TaskCompletion {
                task_type,
                task: k as u32,
                outcome: Outcome::Success,
            };
            interfaces.send(astronaut, message).map_err(exec)?;
            Ok(format!("{task} reported done"))
        }
        PanelCommand::Answer { task, yes } => {
            let k = task_index(task)?;
            let asked = matches!(
                &snap.tasks.get(k).map(|t| &t.status),
                Some(TaskStatus::AwaitingApproval { astronaut: a }) if a == astronaut
            );
            if !asked {
                return Err(PanelError::Conflict(format!(
                    "{astronaut} has not been asked to approve {task}"
                )));
            }
            let message = ToExecutive::Answer {
                task: k as u32,
                yes: *yes,
            };
            interfaces.send(astronaut, message).map_err(exec)?;
            Ok(format!(
                "{task} {}",
                if *yes { "approved" } else { "refused" }
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Mission;

    fn keyed_mission() -> Mission {
        let scenario = crate::planner::builtin::scenario("thesis-base").expect("built-in");
        Mission::loopback(scenario, 1.0)
    }

    fn keyed() -> PanelAuth {
        PanelAuth::new(&keyed_mission().scenario, &[("astronaut0".into(), [7; 32])])
    }

    #[test]
    fn a_keyed_astronauts_panel_takes_only_its_own_token() {
        let auth = keyed();
        let token = panel_token(&[7; 32], "astronaut0");
        assert_eq!(token.len(), 32);
        assert!(auth.needs_token("astronaut0"));
        assert_eq!(auth.check("astronaut0", Some(&token)), Ok(()));
        assert_eq!(
            auth.check("astronaut0", None),
            Err(PanelError::TokenMissing("astronaut0".into()))
        );
        let other = panel_token(&[8; 32], "astronaut0");
        for bad in [
            other.as_str(),
            "",
            "zz",
            &token[..31],
            "not hex at all, but 32 bytes!!!!",
        ] {
            assert_eq!(
                auth.check("astronaut0", Some(bad)),
                Err(PanelError::TokenWrong("astronaut0".into())),
                "{bad:?}"
            );
        }
        assert_eq!(
            auth.check("rover1", Some(&token)),
            Err(PanelError::UnknownAstronaut("rover1".into())),
            "a rover has no panel"
        );
    }

    #[test]
    fn an_astronaut_without_a_key_needs_no_token() {
        let scenario = crate::planner::builtin::scenario("thesis-base").expect("built-in");
        let auth = PanelAuth::new(&scenario, &[]);
        assert!(!auth.needs_token("astronaut0"));
        assert_eq!(auth.check("astronaut0", None), Ok(()));
    }

    #[test]
    fn tokens_differ_between_astronauts_under_one_key() {
        let k = [1; 32];
        assert_ne!(panel_token(&k, "astronaut0"), panel_token(&k, "astronaut1"));
    }

    #[test]
    fn commands_parse_from_the_pages_json_and_nothing_else() {
        assert_eq!(
            parse_command(br#"{"command":"help"}"#),
            Ok(PanelCommand::Help)
        );
        assert_eq!(
            parse_command(br#"{"command":"answer","task":"t1","yes":true}"#),
            Ok(PanelCommand::Answer {
                task: "t1".into(),
                yes: true
            })
        );
        for bad in [
            &b"{}"[..],
            b"help",
            br#"{"command":"launch"}"#,
            br#"{"command":"help","extra":1}"#,
            br#"{"command":"answer","task":"t1"}"#,
            b"\xff\xfe",
        ] {
            assert!(
                matches!(parse_command(bad), Err(PanelError::Malformed(_))),
                "{bad:?}"
            );
        }
    }

    fn snapshot_of(m: &Mission) -> Snapshot {
        let cfg = crate::executive::ExecConfig {
            speedup: 1.0,
            planner: m.planner.clone(),
            monitor: m.monitor.clone(),
            team_timeout_s: 30.0,
        };
        crate::executive::Executive::new(m.scenario.clone(), cfg).snapshot()
    }

    #[test]
    fn a_tool_must_be_a_competence_some_rover_has() {
        let m = keyed_mission();
        let snap = snapshot_of(&m);
        let (ifaces, _merge) = Interfaces::new();
        let ask = |c: &str| {
            apply(
                &PanelCommand::Tool {
                    competence: c.into(),
                },
                "astronaut0",
                &m.scenario,
                &snap,
                &ifaces,
            )
        };
        assert!(ask("DRILLING").is_ok());
        assert_eq!(
            ifaces.flags("astronaut0").help.map(|h| format!("{h:?}")),
            Some("Competence(\"DRILLING\")".into())
        );
        for bad in ["GRABBING", "drilling", "", &"X".repeat(5000)] {
            let e = ask(bad).unwrap_err();
            assert_eq!(e.status(), 422, "{bad}");
        }
    }

    #[test]
    fn done_and_answers_need_a_task_that_exists_and_is_the_astronauts() {
        let m = keyed_mission();
        let snap = snapshot_of(&m);
        let (ifaces, _merge) = Interfaces::new();
        let run = |c: PanelCommand| apply(&c, "astronaut0", &m.scenario, &snap, &ifaces);
        let e = run(PanelCommand::Done { task: "t99".into() }).unwrap_err();
        assert_eq!(e, PanelError::UnknownTask("t99".into()));
        assert_eq!(e.status(), 404);
        let e = run(PanelCommand::Done { task: "t3".into() }).unwrap_err();
        assert_eq!(e.status(), 409, "nothing is under way before the plan");
        let e = run(PanelCommand::Answer {
            task: "t1".into(),
            yes: true,
        })
        .unwrap_err();
        assert_eq!(e.status(), 409, "nobody asked");
    }
}

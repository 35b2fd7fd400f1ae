//! Astronaut interfaces beside the agent's own link, such as the web panel of thesis
//! 7.1: what they say reaches the executive as the same [`Input::Message`] a radio
//! delivers, so the executive cannot tell a panel from a radio.
//!
//! A task completion or an approval answer is a whole message and goes in as it is.
//! The help and leave-plan flags are state that every astronaut Update carries, so a
//! flag set on a panel is merged into each Update of that astronaut from its link (help
//! when either asks, an emergency before a tool request; left when either says so), and
//! the astronaut's latest Update is handed in again at once with the new flags: the
//! executive hears of a press without waiting for the next Update, and a radio that
//! keeps reporting "no help" does not cancel a panel's call.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use protocol::{AstronautStatus, HelpType, ToExecutive, Update};
use tokio::sync::mpsc;

use super::core::Input;
use crate::ids::AgentId;

/// Interface messages buffered for the executive.
pub const INTERFACE_QUEUE: usize = 64;

/// The flags an astronaut set on its interface.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct InterfaceFlags {
    /// Help asked for, and which.
    pub help: Option<HelpType>,
    /// The astronaut left the plan.
    pub left: bool,
}

/// Why an interface message was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InterfaceError {
    /// The executive is this far behind; try again.
    #[error("the executive is busy - try again")]
    Busy,
    /// The mission is over.
    #[error("the mission is over")]
    Closed,
}

/// What an interface hands to the runner.
#[derive(Debug)]
pub enum InterfaceMessage {
    /// A message as if from `agent`'s link.
    Message {
        /// The astronaut whose interface it came from.
        agent: AgentId,
        /// The message (boxed: most are small, an image chunk is not).
        message: Box<ToExecutive>,
    },
    /// `agent`'s flags changed: its latest Update goes in again with them.
    Flags {
        /// The astronaut whose flags changed.
        agent: AgentId,
    },
}

/// The handle interfaces speak through; cheap to clone.
#[derive(Clone, Debug)]
pub struct Interfaces {
    tx: mpsc::Sender<InterfaceMessage>,
    flags: Arc<Mutex<HashMap<AgentId, InterfaceFlags>>>,
}

impl Interfaces {
    /// A handle and the runner's end of it.
    pub fn new() -> (Self, InterfaceMerge) {
        let (tx, rx) = mpsc::channel(INTERFACE_QUEUE);
        let flags = Arc::new(Mutex::new(HashMap::new()));
        let merge = InterfaceMerge {
            rx,
            flags: Arc::clone(&flags),
            last: HashMap::new(),
        };
        (Self { tx, flags }, merge)
    }

    /// Hands `message` in as if `agent`'s link had delivered it.
    pub fn send(&self, agent: &str, message: ToExecutive) -> Result<(), InterfaceError> {
        self.push(InterfaceMessage::Message {
            agent: agent.into(),
            message: Box::new(message),
        })
    }

    /// Changes `agent`'s flags and tells the executive.
    pub fn set_flags(
        &self,
        agent: &str,
        change: impl FnOnce(&mut InterfaceFlags),
    ) -> Result<(), InterfaceError> {
        {
            let mut all = self.flags.lock().unwrap_or_else(PoisonError::into_inner);
            change(all.entry(AgentId::from(agent)).or_default());
        }
        self.push(InterfaceMessage::Flags {
            agent: agent.into(),
        })
    }

    /// `agent`'s flags now.
    pub fn flags(&self, agent: &str) -> InterfaceFlags {
        let all = self.flags.lock().unwrap_or_else(PoisonError::into_inner);
        all.get(agent).cloned().unwrap_or_default()
    }

    fn push(&self, m: InterfaceMessage) -> Result<(), InterfaceError> {
        self.tx.try_send(m).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => InterfaceError::Busy,
            mpsc::error::TrySendError::Closed(_) => InterfaceError::Closed,
        })
    }
}

/// The runner's end: merges the flags into link Updates and turns interface messages
/// into executive inputs.
#[derive(Debug)]
pub struct InterfaceMerge {
    rx: mpsc::Receiver<InterfaceMessage>,
    flags: Arc<Mutex<HashMap<AgentId, InterfaceFlags>>>,
    /// Each astronaut's latest Update from its link, as it came.
    last: HashMap<AgentId, Update>,
}

impl InterfaceMerge {
    /// The next interface message.
    pub async fn recv(&mut self) -> Option<InterfaceMessage> {
        self.rx.recv().await
    }

    /// An input from the link, with the interface's flags merged into an astronaut's
    /// Update.
    pub fn on_link(&mut self, input: Input) -> Input {
        match input {
            Input::Message {
                agent,
                message: ToExecutive::Update(u),
                at_s,
            } if u.astronaut.is_some() => {
                self.last.insert(agent.clone(), u.clone());
                let merged = self.merged(agent.as_str(), u);
                Input::Message {
                    agent,
                    message: ToExecutive::Update(merged),
                    at_s,
                }
            }
            other => other,
        }
    }

    /// The input an interface message makes at wall time `at_s`; `None` when a flag
    /// change finds no Update to carry it yet (the flags then ride on the first one).
    pub fn on_interface(&mut self, m: InterfaceMessage, at_s: f64) -> Option<Input> {
        let (agent, message) = match m {
            InterfaceMessage::Message { agent, message } => (agent, *message),
            InterfaceMessage::Flags { agent } => {
                let u = self.last.get(&agent)?.clone();
                let merged = ToExecutive::Update(self.merged(agent.as_str(), u));
                (agent, merged)
            }
        };
        Some(Input::Message {
            agent,
            message,
            at_s,
        })
    }

    fn merged(&self, agent: &str, mut u: Update) -> Update {
        let flags = {
            let all = self.flags.lock().unwrap_or_else(PoisonError::into_inner);
            all.get(agent).cloned().unwrap_or_default()
        };
        let own = u.astronaut.take().unwrap_or(AstronautStatus {
            disabled: false,
            require_help: false,
            help: None,
        });
        let own_help = if own.require_help { own.help } else { None };
        let help = match (own_help, flags.help) {
            (Some(HelpType::Emergency), _) | (_, Some(HelpType::Emergency)) => {
                Some(HelpType::Emergency)
            }
            (Some(h), _) | (None, Some(h)) => Some(h),
            (None, None) => None,
        };
        u.astronaut = Some(AstronautStatus {
            disabled: own.disabled || flags.left,
            require_help: help.is_some(),
            help,
        });
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn update(status: AstronautStatus) -> Input {
        Input::Message {
            agent: "astronaut0".into(),
            message: ToExecutive::Update(Update {
                x: 1.0,
                y: 2.0,
                heading: 0.0,
                speed: 0.0,
                energy: 50.0,
                astronaut: Some(status),
            }),
            at_s: 1.0,
        }
    }

    fn quiet() -> AstronautStatus {
        AstronautStatus {
            disabled: false,
            require_help: false,
            help: None,
        }
    }

    fn status_of(input: &Input) -> AstronautStatus {
        match input {
            Input::Message {
                message: ToExecutive::Update(u),
                ..
            } => u.astronaut.clone().expect("an astronaut update"),
            other => panic!("not an update: {other:?}"),
        }
    }

    #[test]
    fn a_panel_call_for_help_survives_the_radio_saying_no_help() {
        let (ifaces, mut merge) = Interfaces::new();
        assert!(status_of(&merge.on_link(update(quiet()))).help.is_none());
        ifaces
            .set_flags("astronaut0", |f| f.help = Some(HelpType::Emergency))
            .unwrap();
        let m = merge.rx.try_recv().unwrap();
        let replay = merge.on_interface(m, 2.0).expect("the last update again");
        let s = status_of(&replay);
        assert!(s.require_help && s.help == Some(HelpType::Emergency));
        // The radio's next update still says no help: the call stands.
        let next = merge.on_link(update(quiet()));
        assert_eq!(status_of(&next).help, Some(HelpType::Emergency));
    }

    #[test]
    fn an_emergency_from_either_side_wins_over_a_tool_request() {
        let (ifaces, mut merge) = Interfaces::new();
        let tool = HelpType::Competence(protocol::name("DRILLING").unwrap());
        ifaces
            .set_flags("astronaut0", |f| f.help = Some(tool.clone()))
            .unwrap();
        let radio_emergency = AstronautStatus {
            disabled: false,
            require_help: true,
            help: Some(HelpType::Emergency),
        };
        let s = status_of(&merge.on_link(update(radio_emergency)));
        assert_eq!(s.help, Some(HelpType::Emergency));
        let s = status_of(&merge.on_link(update(quiet())));
        assert_eq!(s.help, Some(tool));
    }

    #[test]
    fn leaving_on_the_panel_and_rejoining_there_follow_the_panel() {
        let (ifaces, mut merge) = Interfaces::new();
        ifaces.set_flags("astronaut0", |f| f.left = true).unwrap();
        assert!(status_of(&merge.on_link(update(quiet()))).disabled);
        ifaces.set_flags("astronaut0", |f| f.left = false).unwrap();
        assert!(!status_of(&merge.on_link(update(quiet()))).disabled);
    }

    #[test]
    fn a_flag_change_before_any_update_waits_for_the_first_one() {
        let (ifaces, mut merge) = Interfaces::new();
        ifaces.set_flags("astronaut0", |f| f.left = true).unwrap();
        let m = merge.rx.try_recv().unwrap();
        assert!(merge.on_interface(m, 0.5).is_none());
        assert!(status_of(&merge.on_link(update(quiet()))).disabled);
    }

    #[test]
    fn a_full_queue_is_busy_and_a_gone_runner_is_closed() {
        let (ifaces, merge) = Interfaces::new();
        for _ in 0..INTERFACE_QUEUE {
            ifaces
                .send("astronaut0", ToExecutive::Answer { task: 0, yes: true })
                .unwrap();
        }
        assert_eq!(
            ifaces.send("astronaut0", ToExecutive::Answer { task: 0, yes: true }),
            Err(InterfaceError::Busy)
        );
        drop(merge);
        assert_eq!(
            ifaces.send("astronaut0", ToExecutive::Answer { task: 0, yes: true }),
            Err(InterfaceError::Closed)
        );
    }
}

//! Approval tasks: the result (the rover's image) goes to an astronaut, whose yes/no
//! completes or fails the task. A request whose astronaut can no longer answer moves
//! to another astronaut, so the mission never waits on someone who is gone.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use protocol::image::Reassembler;
use protocol::{ImageChunk, ToAgent};
use serde::Serialize;

use super::core::Executive;
use super::event::ExecEvent;
use super::state::{LinkState, TaskStatus};
use crate::ids::{AgentId, TaskId};

/// A whole image received from an agent.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredImage {
    /// The sender's image id.
    pub id: u32,
    /// The bytes as the rover sent them.
    pub bytes: Arc<[u8]>,
}

/// An approval waiting for its answer, as the astronaut's interface shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Approval {
    /// The task whose result is to be approved.
    pub task: TaskId,
    /// The astronaut asked; only its answer counts.
    pub astronaut: AgentId,
    /// The agent whose result it is, when one sent an image.
    pub image_from: Option<AgentId>,
    /// The image id sent with the request (0: none).
    pub image: u32,
    /// Image size in bytes.
    pub image_len: usize,
    /// The image itself, for the interface to show; not serialised.
    #[serde(skip)]
    pub image_bytes: Option<Arc<[u8]>>,
}

/// Largest image accepted from an agent, bytes.
const MAX_IMAGE: usize = 1 << 20;
/// An image whose chunks stop coming is dropped after this long, ms.
const IMAGE_TIMEOUT_MS: u64 = 30_000;
/// Images under reassembly at once, per agent.
const IMAGES_AT_ONCE: usize = 4;

/// What the approval rules keep: the requests waiting for an answer, and the images
/// that become a request's evidence. Only the approval rules below change it.
#[derive(Debug, Default)]
pub(super) struct Approvals {
    /// Requests waiting for an answer, by task index.
    waiting: BTreeMap<usize, Approval>,
    /// Each agent's images under reassembly.
    incoming: HashMap<AgentId, Reassembler>,
    /// Each agent's last whole image, until a result of its is sent for approval.
    latest: HashMap<AgentId, StoredImage>,
}

impl Approvals {
    /// Takes a chunk of an image from `agent` at `now_ms`; a whole image replaces the
    /// agent's last one. A chunk the reassembler refuses is dropped.
    pub(super) fn accept_chunk(&mut self, agent: &AgentId, chunk: &ImageChunk, now_ms: u64) {
        let r = (self.incoming.entry(agent.clone()))
            .or_insert_with(|| Reassembler::new(MAX_IMAGE, IMAGE_TIMEOUT_MS, IMAGES_AT_ONCE));
        if let Ok(Some(bytes)) = r.accept(chunk, now_ms) {
            let image = StoredImage {
                id: chunk.image,
                bytes: bytes.into(),
            };
            self.latest.insert(agent.clone(), image);
        }
    }

    /// The requests waiting for an answer, in task order.
    pub(super) fn pending(&self) -> Vec<Approval> {
        self.waiting.values().cloned().collect()
    }

    /// `(task, image)` of every request waiting on `astronaut`.
    fn asked_of(&self, astronaut: &AgentId) -> Vec<(u32, u32)> {
        (self.waiting.iter())
            .filter(|(_, a)| a.astronaut == *astronaut)
            .map(|(&task, a)| (task as u32, a.image))
            .collect()
    }
}

impl Executive {
    /// The members finished an approval task: ask an astronaut, or accept the result
    /// when none can answer.
    pub(super) fn ask_approval(&mut self, task: usize, members: &[AgentId]) {
        let image = members.iter().find_map(|m| {
            let img = self.approvals.latest.remove(m)?;
            Some((m.clone(), img))
        });
        let approval = Approval {
            task: self.tasks[task].id.clone(),
            astronaut: AgentId::default(),
            image_from: image.as_ref().map(|(m, _)| m.clone()),
            image: image.as_ref().map_or(0, |(_, img)| img.id),
            image_len: image.as_ref().map_or(0, |(_, img)| img.bytes.len()),
            image_bytes: image.map(|(_, img)| img.bytes),
        };
        self.route_approval(task, approval);
    }

    /// Sends `approval` to the first astronaut who can answer, or, when no astronaut
    /// is left who could, accepts the result and says so in the log.
    fn route_approval(&mut self, task: usize, mut approval: Approval) {
        let Some(k) = self.approver() else {
            self.approvals.waiting.remove(&task);
            self.event(ExecEvent::ApprovalSkipped {
                task: approval.task,
            });
            self.mark_done(task);
            return;
        };
        let astronaut = self.agents[k].id.clone();
        approval.astronaut = astronaut.clone();
        self.tasks[task].status = TaskStatus::AwaitingApproval {
            astronaut: astronaut.clone(),
        };
        self.send(
            &astronaut,
            ToAgent::ApprovalRequest {
                task: task as u32,
                image: approval.image,
            },
        );
        self.event(ExecEvent::ApprovalRequested {
            task: approval.task.clone(),
            astronaut,
            image: approval.image,
        });
        self.approvals.waiting.insert(task, approval);
    }

    /// The astronaut to ask: one on a live link first, else one whose link dropped
    /// for a moment (asked again when it returns); never one who left, is lost or is
    /// in trouble.
    fn approver(&self) -> Option<usize> {
        let can_answer = |a: &super::state::AgentState, link: LinkState| {
            a.is_astronaut() && a.link == link && !a.left && !a.in_emergency() && !a.holding
        };
        let on = |link| self.agents.iter().position(|a| can_answer(a, link));
        on(LinkState::Connected).or_else(|| on(LinkState::Disconnected))
    }

    /// Moves every request whose astronaut was lost, left the plan or is in trouble.
    /// A merely disconnected astronaut keeps it: the request is sent again when the
    /// link returns.
    pub(super) fn check_approvals(&mut self) {
        let stranded: Vec<(usize, String)> = (self.approvals.waiting.iter())
            .filter_map(|(&task, a)| {
                let k = self.agent_index(&a.astronaut)?;
                let s = &self.agents[k];
                let why = if s.link == LinkState::Lost {
                    "lost"
                } else if s.left {
                    "left the plan"
                } else if s.in_emergency() || s.holding {
                    "needs help"
                } else {
                    return None;
                };
                Some((task, why.to_string()))
            })
            .collect();
        for (task, why) in stranded {
            let Some(approval) = self.approvals.waiting.remove(&task) else {
                continue;
            };
            self.event(ExecEvent::ApprovalWithdrawn {
                task: approval.task.clone(),
                astronaut: approval.astronaut.clone(),
                reason: why,
            });
            self.route_approval(task, approval);
        }
    }

    /// The astronaut `i` is back on a new link: ask again what it was asked.
    pub(super) fn resend_approvals(&mut self, i: usize) {
        let id = self.agents[i].id.clone();
        for (task, image) in self.approvals.asked_of(&id) {
            self.send(&id, ToAgent::ApprovalRequest { task, image });
        }
    }

    /// An answer from agent `i`; only the astronaut asked may give it.
    pub(super) fn on_answer(&mut self, i: usize, task: usize, yes: bool) {
        let id = self.agents[i].id.clone();
        let Some(t) = self.tasks.get(task) else {
            return;
        };
        let TaskStatus::AwaitingApproval { astronaut } = &t.status else {
            return;
        };
        if *astronaut != id {
            return;
        }
        self.approvals.waiting.remove(&task);
        self.event(ExecEvent::ApprovalAnswered {
            task: t.id.clone(),
            yes,
        });
        if yes {
            self.mark_done(task);
        } else {
            self.task_failed(task, &[], &id, "the astronaut refused the result");
        }
    }

    /// Approvals waiting for an answer, in task order.
    pub fn pending_approvals(&self) -> Vec<Approval> {
        self.approvals.pending()
    }
}

//! Approval tasks: the result (the rover's image) goes to an astronaut, whose yes/no
//! completes or fails the task. A request whose astronaut can no longer answer moves
//! to another astronaut, so the mission never waits on someone who is gone.

use std::sync::Arc;

use protocol::ToAgent;
use serde::Serialize;

use super::core::Executive;
use super::event::ExecEvent;
use super::state::{LinkState, TaskStatus};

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
    /// Task id.
    pub task: String,
    /// The astronaut asked.
    pub astronaut: String,
    /// The agent whose result it is, when one sent an image.
    pub image_from: Option<String>,
    /// The image id sent with the request (0: none).
    pub image: u32,
    /// Image size in bytes.
    pub image_len: usize,
    /// The image itself, for the interface to show; not serialised.
    #[serde(skip)]
    pub image_bytes: Option<Arc<[u8]>>,
}

impl Executive {
    /// The members finished an approval task: ask an astronaut, or accept the result
    /// when none can answer.
    pub(super) fn ask_approval(&mut self, task: usize, members: &[String]) {
        let image = members.iter().find_map(|m| {
            let j = self.agent_index(m)?;
            let img = self.agents[j].last_image.take()?;
            Some((m.clone(), img))
        });
        let approval = Approval {
            task: self.tasks[task].id.clone(),
            astronaut: String::new(),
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
            self.approvals.remove(&task);
            self.event(ExecEvent::ApprovalSkipped {
                task: approval.task,
            });
            self.mark_done(task);
            return;
        };
        let astronaut = self.agents[k].spec.id.clone();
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
        self.approvals.insert(task, approval);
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
        let stranded: Vec<(usize, String)> = self
            .approvals
            .iter()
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
            let Some(approval) = self.approvals.remove(&task) else {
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
        let id = self.agents[i].spec.id.clone();
        let again: Vec<(u32, u32)> = self
            .approvals
            .iter()
            .filter(|(_, a)| a.astronaut == id)
            .map(|(&task, a)| (task as u32, a.image))
            .collect();
        for (task, image) in again {
            self.send(&id, ToAgent::ApprovalRequest { task, image });
        }
    }

    /// An answer from agent `i`; only the astronaut asked may give it.
    pub(super) fn on_answer(&mut self, i: usize, task: usize, yes: bool) {
        let id = self.agents[i].spec.id.clone();
        let Some(t) = self.tasks.get(task) else {
            return;
        };
        let TaskStatus::AwaitingApproval { astronaut } = &t.status else {
            return;
        };
        if *astronaut != id {
            return;
        }
        self.approvals.remove(&task);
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
        self.approvals.values().cloned().collect()
    }
}

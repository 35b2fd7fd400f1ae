//! The coordination executive (thesis 3.3): dispatches each agent's plan as its
//! preconditions come true, monitors the team at 10 Hz, and re-plans when something
//! goes wrong (thesis 4.2.4).
//!
//! - [`core`]: the decisions, as a plain state machine ([`Executive::handle`]).
//! - [`dispatch`] and [`contingency`]: preconditions, arrivals, plan application; help
//!   requests, lateness, the re-plan scenario.
//! - [`runner`]: the tokio tasks around it ([`run_mission`]).
//! - [`approval`]: results an astronaut must accept.
//! - [`outgoing`]: every message to an agent, finite by construction.
//! - [`event`] and [`snapshot`]: what the log, the terminal and the UI see.
//! - [`interface`]: astronaut interfaces beside the links (the web panel).
//!
//! [`Executive`] holds the team (agents and tasks, keyed by their ids) and three parts
//! that own their state behind private fields: `Dispatch` (the plan carried out and the
//! planning cycle), `Contingencies` (help asked and refused, the last lateness
//! re-plan) and `Approvals` (requests awaiting an answer and their images). Each
//! sibling file adds the rules of its part to `Executive`; the part's fields are
//! private to that file, so the other files go through its methods.

pub mod approval;
pub mod contingency;
pub mod core;
pub mod dispatch;
pub mod energy;
pub mod event;
pub mod interface;
pub mod lateness;
pub mod outgoing;
pub mod runner;
pub mod shift;
pub mod snapshot;
pub mod state;

pub use self::core::{Effect, ExecConfig, Executive, Input, PlanRequest};
pub use approval::Approval;
pub use event::{ExecEvent, MissionSummary, ReplanReason, TimedEvent};
pub use interface::{InterfaceError, InterfaceFlags, Interfaces};
pub use runner::{Observers, RunError, run_mission};
pub use snapshot::Snapshot;

#[cfg(test)]
mod tests;

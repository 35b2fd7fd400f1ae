//! Base station of a mixed astronaut-rover exploration team (Ransan 2006): it plans the
//! team's work, dispatches it over the agents' links, watches the mission and re-plans
//! when something goes wrong.
//!
//! - [`planner`]: the design-to-time team planner (chapter 3) as pure, synchronous
//!   algorithms: scenario files and built-ins, the compiled model, the anytime search,
//!   emergency mode, the plan format and its validator, the expected state part-way
//!   through a plan, and the plot. Nothing in it knows about sockets or tokio.
//! - [`executive`]: the coordination executive (thesis 3.3) that dispatches a plan,
//!   monitors the team and re-plans; a state machine plus the tokio tasks around it.
//! - [`link`]: the agent link (`spec/protocol.md`): connections over TCP and serial
//!   radios, the handshake, and the server that registers agents.
//! - [`ids`]: [`AgentId`](ids::AgentId) and [`TaskId`](ids::TaskId), the names agents
//!   and tasks go by in the executive, its events and the UI.
//! - [`mission`]: the running mission's configuration file (`basestation run`).
//! - [`mission_log`]: the running mission's MCAP log and its read-back summary.
//! - [`sim_agent`]: simulated rovers and astronauts that speak the real protocol.
//! - [`demo`]: a whole mission with simulated agents on this machine.
//! - [`ui`]: the web UI: the live mission view and the astronaut's panel.
//! - `cli` (in the `basestation` binary, not this library): the command line, one file
//!   per command group, turning arguments into calls of the modules above.
//!
//! The planner's main types are re-exported here: [`Planner`], [`Budget`],
//! [`Scenario`], [`Plan`] and their companions.

pub mod demo;
pub mod executive;
pub mod ids;
pub mod link;
pub mod mission;
pub mod mission_log;
pub mod planner;
pub mod sim_agent;
pub mod ui;

pub use planner::plan::{Action, Plan, Score, Unassigned};
pub use planner::scenario::{Scenario, ScenarioError};
pub use planner::{
    Branching, Budget, BudgetError, CancelToken, Improvement, PlanError, PlanOutcome, Planner,
};

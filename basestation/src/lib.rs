//! Base station of a mixed astronaut-rover exploration team: the world model, scenario
//! files and the design-to-time team planner of Ransan (2006), chapter 3.
//!
//! - [`scenario`]: the scenario file format (TOML or JSON) and its validation.
//! - [`builtin`]: the thesis's scenarios and a generator for more of the same kind;
//!   [`random_team`] generates teams of any size.
//! - [`model`]: the compiled model the search works on.
//! - [`planner`]: the library API, [`Planner::plan`] with a [`Budget`]; the tree search
//!   and, beside it, the large-neighbourhood improvement of complete plans.
//! - [`plan`]: the plan output format and its score; [`validate`] checks any plan.
//! - [`mission_state`]: the state part-way through a plan, to re-plan from.
//! - [`plot`]: the map and Gantt chart of a plan as SVG; [`plot_quality`] adds the
//!   quality of the best plan against planning time.

mod anytime_search;
pub mod builtin;
mod emergency;
mod improve;
pub mod mission_state;
pub mod model;
pub mod plan;
pub mod planner;
pub mod plot;
pub mod plot_quality;
pub mod random_team;
pub mod rng;
pub mod scenario;
mod search_state;
pub mod validate;

pub mod demo;
pub mod executive;
pub mod link;
pub mod mission;
pub mod mission_log;
pub mod sim_agent;

pub use improve::Improvement;
pub use plan::{Action, Plan, Score, Unassigned};
pub use planner::{Branching, Budget, CancelToken, PlanError, PlanOutcome, Planner};
pub use scenario::{Scenario, ScenarioError};

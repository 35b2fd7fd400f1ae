//! Integration tests of the planner: optimality against an exhaustive solver, property
//! tests over random scenarios, the thesis's cases, emergencies and the command line.

mod anytime;
mod cli;
mod emergency;
mod exhaustive;
mod large_teams;
mod optimality;
mod plot;
mod properties;
mod reasons;
mod scenario_files;

use std::time::Duration;

use basestation::{Branching, Budget, CancelToken, Plan, Planner, Scenario};

/// Plans with one thread until the search is exhausted (or `secs` pass).
pub fn plan_exhaustively(s: &Scenario, branching: Branching, secs: u64) -> Plan {
    let budget = Budget {
        time_limit: Duration::from_secs(secs),
        branching,
        seed: 1,
        threads: 1,
        max_expansions: None,
    };
    Planner::plan(s, &budget, &CancelToken::new(), |_| {})
        .expect("test scenarios are valid")
        .plan
}

/// The agents `plan` gives `task` to.
pub fn doers(plan: &Plan, task: &str) -> Vec<String> {
    plan.actions
        .iter()
        .find(|a| a.task() == Some(task))
        .unwrap_or_else(|| panic!("{task} is not planned: {:?}", plan.unassigned))
        .agents()
        .to_vec()
}

//! The scenario loader, TOML and JSON (`basestation::planner::scenario`).
//!
//! A scenario that loads must pass its own validation, come back unchanged through
//! both formats, compile into the planning model, and give a plan that the
//! independent plan checker accepts.

use std::time::Duration;

use basestation::planner::model::{Model, ModelError};
use basestation::planner::validate::check_plan;
use basestation::{Branching, Budget, CancelToken, Planner, Scenario};

/// Expansions the planner may spend on one input: enough to build a plan, few
/// enough to keep thousands of inputs a second.
const MAX_EXPANSIONS: u64 = 64;

/// Arbitrary bytes as a TOML scenario file.
pub fn scenario_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(scenario) = Scenario::from_toml_str(text, "fuzz.toml") {
        check_loaded(&scenario);
    }
}

/// Arbitrary bytes as a JSON scenario file.
pub fn scenario_json(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(scenario) = Scenario::from_json_str(text, "fuzz.json") {
        check_loaded(&scenario);
    }
}

/// What every loaded scenario must satisfy.
pub(crate) fn check_loaded(scenario: &Scenario) {
    let violations = scenario.violations();
    assert!(violations.is_empty(), "loaded but invalid: {violations:?}");

    let toml = scenario.to_toml_string();
    let again = Scenario::from_toml_str(&toml, "round trip")
        .unwrap_or_else(|e| panic!("own TOML does not load: {e}\n{toml}"));
    assert_eq!(&again, scenario, "TOML round trip changed it:\n{toml}");
    let json = serde_json::to_string(scenario).expect("a scenario is JSON-representable");
    let again = Scenario::from_json_str(&json, "round trip")
        .unwrap_or_else(|e| panic!("own JSON does not load: {e}\n{json}"));
    assert_eq!(&again, scenario, "JSON round trip changed it:\n{json}");

    let model = match Model::new(scenario) {
        Ok(m) => m,
        // A limit of the model's bit masks that validation leaves to the planner,
        // which says so in its error.
        Err(ModelError::TooManyCompetences) => return,
        Err(e) => panic!("a validated scenario does not compile: {e}"),
    };
    let budget = Budget {
        time_limit: Duration::from_secs(30),
        branching: Branching::Fixed(2),
        seed: 1,
        threads: 1,
        max_expansions: Some(MAX_EXPANSIONS),
    };
    let outcome = Planner::plan_model(&model, &budget, &CancelToken::new(), |_| {})
        .unwrap_or_else(|e| panic!("a compiled scenario does not plan: {e}"));
    if let Err(violations) = check_plan(&model, &outcome.plan) {
        panic!("the planner's plan breaks the rules: {violations:?}");
    }
}

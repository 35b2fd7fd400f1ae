//! Every task left undone gets a reason a user can act on.

use basestation::planner::builtin;
use basestation::planner::scenario::TaskSpec;
use basestation::{Branching, Plan};

use super::plan_exhaustively;

fn reason<'p>(plan: &'p Plan, task: &str) -> &'p str {
    plan.unassigned
        .iter()
        .find(|u| u.task == task)
        .map(|u| u.reason.as_str())
        .unwrap_or_else(|| panic!("{task} should be unassigned: {:?}", plan.unassigned))
}

#[test]
fn undone_tasks_name_the_missing_competence_prerequisite_or_energy() {
    let mut s = builtin::scenario("thesis-base").unwrap();
    let template = s.tasks[0].clone();
    let extra = |id: &str, comps: &[&str], pos: [f64; 2], after: &[&str]| TaskSpec {
        id: id.into(),
        position: pos,
        competences: comps.iter().map(|c| c.to_string()).collect(),
        after: after.iter().map(|c| c.to_string()).collect(),
        ..template.clone()
    };
    s.tasks
        .push(extra("seismic", &["SEISMOMETER"], [5.0, 5.0], &[]));
    s.tasks.push(extra(
        "after_seismic",
        &["DRILLING"],
        [5.0, 6.0],
        &["seismic"],
    ));
    s.tasks
        .push(extra("far_away", &["DRILLING"], [5000.0, 0.0], &[]));
    s.state.disabled.push("rover1".into());
    s.tasks.push(extra(
        "storage_and_water",
        &["WATER_ANALYSIS", "STORAGE"],
        [1.0, 1.0],
        &[],
    ));
    let plan = plan_exhaustively(&s, Branching::Widening { max: usize::MAX }, 20);
    assert!(
        reason(&plan, "seismic").starts_with("no available agent or coalition has SEISMOMETER")
    );
    assert!(reason(&plan, "after_seismic").starts_with("needs seismic done first"));
    assert!(reason(&plan, "far_away").starts_with("not enough energy in any capable agent"));
    // rover1 is disabled; rover3 (water) and rover2 (storage) can still pair up.
    assert!(
        plan.actions
            .iter()
            .any(|a| a.task() == Some("storage_and_water"))
    );
    assert!(
        plan.actions
            .iter()
            .all(|a| !a.agents().iter().any(|x| x == "rover1"))
    );
}

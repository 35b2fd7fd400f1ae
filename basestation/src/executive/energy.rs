//! Energy a plan expects an agent to spend (`spec/planning.md`, "Semantics": a
//! traverse costs distance times energy per metre, each member pays a task's energy).

use crate::planner::plan::{Action, Plan};
use crate::planner::scenario::{AgentSpec, Scenario};

/// Energy `agent` spends over the whole of `plan`, starting from `spec` (where and
/// with what the plan found it).
pub fn planned_use(scenario: &Scenario, plan: &Plan, spec: &AgentSpec) -> f64 {
    let agent = spec.id.as_str();
    let mut at = spec.position;
    let mut used = 0.0;
    for action in plan
        .actions
        .iter()
        .filter(|a| a.agents().iter().any(|x| x == agent))
    {
        match action {
            Action::Goto { to, .. } => {
                used += (to[0] - at[0]).hypot(to[1] - at[1]) * spec.energy_per_meter;
                at = *to;
            }
            Action::Execute { task, .. } | Action::Cooperate { task, .. } => {
                used += scenario
                    .tasks
                    .iter()
                    .find(|t| &t.id == task)
                    .map_or(0.0, |t| t.energy);
            }
            // The astronaut's position is not in the plan; a rescue's distance is
            // its duration at the rescuer's speed.
            Action::Rescue { start_s, end_s, .. } => {
                used += (end_s - start_s) * spec.speed * spec.energy_per_meter
            }
        }
    }
    used
}

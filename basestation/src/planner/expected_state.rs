//! The expected state part-way through a plan, as a scenario to re-plan from.
//!
//! The spec expresses a re-plan through the scenario itself: tasks finished go to
//! `state.done`, and every agent's `position` and `energy` become its current values
//! (`spec/planning.md`, `[state]`). This is what the executive hands the planner when
//! something goes wrong; here it is computed from the plan's expectations, which is
//! also how a re-plan is rehearsed before a mission.

use super::model::Point;
use super::plan::{Action, Plan};
use super::scenario::Scenario;

/// `scenario` as it is expected to stand `at_s` seconds into `plan`.
///
/// A task that has ended is done; one still under way is not (its energy is not yet
/// spent and it is planned again). An agent in a traverse is where the straight line
/// puts it, having spent the energy of the distance covered.
pub fn expected_state(scenario: &Scenario, plan: &Plan, at_s: f64) -> Scenario {
    let mut next = scenario.clone();
    let mut pos: Vec<Point> = scenario.agents.iter().map(|a| a.position.into()).collect();
    for action in &plan.actions {
        if action.start_s() >= at_s {
            continue;
        }
        let finished = action.end_s() <= at_s;
        let fraction = if finished {
            1.0
        } else {
            let span = action.end_s() - action.start_s();
            if span > 0.0 {
                (at_s - action.start_s()) / span
            } else {
                1.0
            }
        };
        match action {
            Action::Goto { agents, to, .. } => {
                for id in agents {
                    let Some(i) = scenario.agents.iter().position(|a| &a.id == id) else {
                        continue;
                    };
                    move_towards(&mut next, &mut pos, i, (*to).into(), fraction);
                }
            }
            Action::Rescue { agents, target, .. } => {
                let Some(t) = scenario.agents.iter().position(|a| &a.id == target) else {
                    continue;
                };
                let dest = pos[t];
                for id in agents {
                    let Some(i) = scenario.agents.iter().position(|a| &a.id == id) else {
                        continue;
                    };
                    move_towards(&mut next, &mut pos, i, dest, fraction);
                }
            }
            Action::Execute { agents, task, .. } | Action::Cooperate { agents, task, .. } => {
                if !finished {
                    continue;
                }
                let Some(spec) = scenario.tasks.iter().find(|t| &t.id == task) else {
                    continue;
                };
                for id in agents {
                    if let Some(a) = next.agents.iter_mut().find(|a| &a.id == id) {
                        a.energy = (a.energy - spec.energy).max(0.0);
                    }
                }
                if !next.state.done.contains(task) {
                    next.state.done.push(task.clone());
                }
            }
        }
    }
    for (a, p) in next.agents.iter_mut().zip(&pos) {
        a.position = [p.x, p.y];
    }
    next
}

fn move_towards(next: &mut Scenario, pos: &mut [Point], i: usize, dest: Point, fraction: f64) {
    let from = pos[i];
    let to = Point {
        x: from.x + (dest.x - from.x) * fraction,
        y: from.y + (dest.y - from.y) * fraction,
    };
    let agent = &mut next.agents[i];
    agent.energy = (agent.energy - from.distance(to) * agent.energy_per_meter).max(0.0);
    pos[i] = to;
}

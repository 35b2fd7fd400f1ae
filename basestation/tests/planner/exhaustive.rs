//! A brute-force solver for small instances, written apart from the planner.
//!
//! It appends (task, covering coalition) steps in every order - no branching limit, no
//! canonical order, every minimal covering set found by brute force - and remembers the
//! states it has seen, since appends for disjoint agents commute. Exponential; meant
//! for up to about nine tasks.

use std::collections::HashSet;

use basestation::planner::model::{Model, Point};

#[derive(Clone, Copy)]
struct Agent {
    pos: Point,
    free: f64,
    energy: f64,
}

/// The best (value, makespan) of any valid plan of a model without help requests.
pub fn optimum(model: &Model) -> (f64, f64) {
    let n = model.agents.len();
    assert!(n <= 6 && model.help.is_empty());
    let usable: Vec<usize> = (0..n).filter(|&a| !model.agents[a].disabled).collect();
    // Every subset of usable agents that covers the task and has no covering proper
    // subset (the spec allows minimal coalitions only: extra members only cost).
    let covers = |m: u32, need: u64| {
        (0..usable.len())
            .filter(|i| m & (1 << i) != 0)
            .fold(0, |c, i| c | model.agents[usable[i]].competences)
            & need
            == need
    };
    let covering: Vec<Vec<Vec<usize>>> = model
        .tasks
        .iter()
        .map(|t| {
            (1u32..(1 << usable.len()))
                .filter(|&m| covers(m, t.competences))
                .filter(|&m| {
                    (0..usable.len()).all(|i| {
                        m & (1 << i) == 0 || m == 1 << i || !covers(m & !(1 << i), t.competences)
                    })
                })
                .map(|m| {
                    (0..usable.len())
                        .filter(|i| m & (1 << i) != 0)
                        .map(|i| usable[i])
                        .collect()
                })
                .collect()
        })
        .collect();
    let agents: Vec<Agent> = model
        .agents
        .iter()
        .map(|a| Agent {
            pos: a.start,
            free: 0.0,
            energy: a.energy,
        })
        .collect();
    let done: Vec<Option<f64>> = model
        .tasks
        .iter()
        .map(|t| t.already_done.then_some(0.0))
        .collect();
    let mut best = (0.0, 0.0);
    let mut seen = HashSet::new();
    search(
        model, &covering, &agents, &done, 0.0, 0.0, &mut best, &mut seen,
    );
    best
}

#[allow(clippy::too_many_arguments)]
fn search(
    model: &Model,
    covering: &[Vec<Vec<usize>>],
    agents: &[Agent],
    done: &[Option<f64>],
    value: f64,
    makespan: f64,
    best: &mut (f64, f64),
    seen: &mut HashSet<Vec<u64>>,
) {
    let key: Vec<u64> = done
        .iter()
        .map(|d| d.map_or(u64::MAX, f64::to_bits))
        .chain(agents.iter().flat_map(|a| {
            [
                a.pos.x.to_bits(),
                a.pos.y.to_bits(),
                a.free.to_bits(),
                a.energy.to_bits(),
            ]
        }))
        .collect();
    if !seen.insert(key) {
        return;
    }
    if value > best.0 + 1e-9 || (value > best.0 - 1e-9 && makespan < best.1 - 1e-9) {
        *best = (value, makespan);
    }
    for (t, task) in model.tasks.iter().enumerate() {
        if done[t].is_some() || task.after.iter().any(|&p| done[p].is_none()) {
            continue;
        }
        let pred_end = task
            .after
            .iter()
            .filter_map(|&p| done[p])
            .fold(0.0, f64::max);
        'sets: for set in &covering[t] {
            let mut next = agents.to_vec();
            let mut start = pred_end;
            for &a in set {
                let spec = &model.agents[a];
                let d = next[a].pos.distance(task.position);
                let cost = d * spec.energy_per_meter + task.energy;
                if cost > next[a].energy + 1e-9 {
                    continue 'sets;
                }
                next[a].energy -= cost;
                start = start.max(next[a].free + d / spec.speed_mps);
            }
            let end = start + task.duration_s;
            for &a in set {
                next[a].pos = task.position;
                next[a].free = end;
            }
            let mut done2 = done.to_vec();
            done2[t] = Some(end);
            search(
                model,
                covering,
                &next,
                &done2,
                value + task.value,
                makespan.max(end),
                best,
                seen,
            );
        }
    }
}

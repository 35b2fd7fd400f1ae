//! Emergency mode: serve the open help requests first, then plan the rest of the work.
//!
//! Thesis 4.2.4: the response to an emergency is to redirect the agent with life
//! support that arrives first. The spec scores an emergency plan by the rescue arrival
//! before anything else, so the rescuer is fixed at the root of the search: only the
//! agents that tie for the earliest arrival are alternatives (one root each), and the
//! rest of the team is planned around them. Several emergencies are served in the
//! order of `state.help`, each by its earliest rescuer among those still free. A
//! rescuer never gets other work, and the astronaut in need is never scheduled
//! (thesis 3.3.1, safety preconditions).

use super::model::{AgentSet, Model, Need, members};
use super::search_state::{HelpService, Root, TIME_EPS, Timeline};

/// The roots to search from, and a note for every request nobody can serve.
pub(crate) fn roots(model: &Model) -> (Vec<Root>, Vec<String>) {
    let timelines: Vec<Timeline> = model
        .agents
        .iter()
        .map(|a| Timeline {
            pos: a.start,
            free_at: 0.0,
            energy_left: a.energy,
        })
        .collect();
    let active = model
        .agents
        .iter()
        .enumerate()
        .filter(|(_, a)| !a.disabled)
        .fold(0, |s: AgentSet, (i, _)| s | (1 << i));
    let mut base = Root {
        timelines,
        active,
        services: Vec::new(),
        rescue_arrival: None,
        makespan: 0.0,
    };
    let mut notes = Vec::new();
    // Astronauts in an emergency cannot help anyone, including each other.
    for h in &model.help {
        if h.need == Need::Emergency {
            base.active &= !(1 << h.astronaut);
        }
    }
    // Rescues are settled before any tool errand: a rescuer sets off at once and is
    // never sent elsewhere first, so its arrival is the direct traverse (thesis 4.2.4).
    let emergencies: Vec<usize> = model
        .help
        .iter()
        .filter(|h| h.need == Need::Emergency)
        .map(|h| h.astronaut)
        .collect();
    let mut roots = rescue_roots(model, base, &emergencies);
    for &astronaut in &emergencies {
        if !rescued(&roots[0], astronaut) {
            notes.push(unserved_note(model, astronaut, Need::Emergency));
        }
    }
    // Tool errands go to whoever is left: a rescuer is no longer active.
    for h in model.help.iter().filter(|h| h.need != Need::Emergency) {
        let mut served = false;
        for root in &mut roots {
            if let Some(&(_, helper)) = arrivals(model, root, h.astronaut, h.need).first() {
                serve(model, root, helper, h.astronaut, false);
                served = true;
            }
        }
        if !served {
            notes.push(unserved_note(model, h.astronaut, h.need));
        }
    }
    (roots, notes)
}

/// The roots after the rescues: the first-listed emergency branches over the rescuers
/// tied on arrival; later ones take their earliest rescuer among those left, so the
/// number of roots never multiplies.
fn rescue_roots(model: &Model, base: Root, emergencies: &[usize]) -> Vec<Root> {
    let mut roots = vec![base];
    for (k, &astronaut) in emergencies.iter().enumerate() {
        let mut next = Vec::with_capacity(roots.len());
        for root in &roots {
            let candidates = arrivals(model, root, astronaut, Need::Emergency);
            let Some(&(earliest, _)) = candidates.first() else {
                next.push(root.clone());
                continue;
            };
            let take = if k == 0 {
                candidates
                    .iter()
                    .take_while(|(t, _)| *t <= earliest + TIME_EPS)
                    .count()
            } else {
                1
            };
            for &(_, rescuer) in &candidates[..take] {
                let mut served = root.clone();
                serve(model, &mut served, rescuer, astronaut, true);
                next.push(served);
            }
        }
        roots = next;
    }
    keep_best_rescues(&mut roots, emergencies);
    roots
}

/// Keeps the roots that rescue the most astronauts (the first-listed ones when the
/// counts tie) and, among those, the earliest rescue arrival: the spec's first score.
fn keep_best_rescues(roots: &mut Vec<Root>, emergencies: &[usize]) {
    let key = |r: &Root| {
        let pattern: Vec<bool> = emergencies.iter().map(|&a| rescued(r, a)).collect();
        (pattern.iter().filter(|&&b| b).count(), pattern)
    };
    let Some(best) = roots.iter().map(key).max() else {
        return;
    };
    roots.retain(|r| key(r) == best);
    let arrival = |r: &Root| r.rescue_arrival.unwrap_or(f64::INFINITY);
    let earliest = roots.iter().map(arrival).fold(f64::INFINITY, f64::min);
    roots.retain(|r| arrival(r) <= earliest + TIME_EPS);
}

/// Whether `root` sends a rescuer to `astronaut`.
fn rescued(root: &Root, astronaut: usize) -> bool {
    root.services
        .iter()
        .any(|s| s.emergency && s.astronaut == astronaut)
}

/// Agents able to answer `need` for `astronaut`, by arrival time then index.
fn arrivals(model: &Model, root: &Root, astronaut: usize, need: Need) -> Vec<(f64, usize)> {
    let target = root.timelines[astronaut].pos;
    let mut out: Vec<(f64, usize)> = members(root.active)
        .filter(|&a| a != astronaut)
        .filter(|&a| match need {
            Need::Emergency => model.agents[a].life_support,
            Need::Competence(c) => model.agents[a].competences & c == c,
        })
        .filter_map(|a| {
            let tl = &root.timelines[a];
            let agent = &model.agents[a];
            let d = tl.pos.distance(target);
            (tl.energy_left >= agent.travel_energy(d)).then(|| (tl.free_at + agent.travel_s(d), a))
        })
        .collect();
    out.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    out
}

/// Sends `helper` to `astronaut` at the root.
fn serve(model: &Model, root: &mut Root, helper: usize, astronaut: usize, emergency: bool) {
    let target = root.timelines[astronaut].pos;
    let agent = &model.agents[helper];
    let tl = &mut root.timelines[helper];
    let d = tl.pos.distance(target);
    let start = tl.free_at;
    let arrival = start + agent.travel_s(d);
    tl.energy_left -= agent.travel_energy(d);
    tl.pos = target;
    tl.free_at = arrival;
    if emergency {
        // The rescuer stays with the astronaut: neither takes another action.
        root.active &= !(1 << helper);
        // With several emergencies the score's rescue arrival is the earliest one.
        root.rescue_arrival = Some(root.rescue_arrival.map_or(arrival, |r| r.min(arrival)));
    } else {
        // The astronaut waits for the competence to arrive before going on.
        let asked = &mut root.timelines[astronaut];
        asked.free_at = asked.free_at.max(arrival);
    }
    root.makespan = root.makespan.max(arrival);
    root.services.push(HelpService {
        helper,
        astronaut,
        emergency,
        start,
        arrival,
    });
}

fn unserved_note(model: &Model, astronaut: usize, need: Need) -> String {
    let who = &model.agents[astronaut].id;
    match need {
        Need::Emergency => format!(
            "emergency of {who} cannot be served: no enabled agent with life support is free (not rescuing someone else) and has the energy to reach it - send help by other means"
        ),
        Need::Competence(c) => {
            let wanted = model.competence_list(c);
            let held = model
                .agents
                .iter()
                .enumerate()
                .any(|(i, a)| i != astronaut && !a.disabled && a.competences & c == c);
            if held {
                format!(
                    "help request of {who} for {wanted} cannot be served: every enabled agent with it is rescuing someone or lacks the energy to reach {who}"
                )
            } else {
                format!(
                    "help request of {who} for {wanted} cannot be served: no enabled agent has {wanted} - check the spelling, or add or re-enable an agent with it"
                )
            }
        }
    }
}

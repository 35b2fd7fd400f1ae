//! `check-plan`: validates any plan against the model, independently of the search.
//!
//! It replays the actions per agent and checks every rule of the spec's "Semantics"
//! section, so a plan made by hand or by another tool is judged the same way.

use std::collections::HashMap;

use super::model::{Model, Need, Point};
use super::plan::{Action, Plan, Score};

/// Slack for times in the output, which are rounded to microseconds.
const TIME_TOL: f64 = 1e-5;
/// Slack for energy sums.
const ENERGY_TOL: f64 = 1e-6;

#[derive(Debug, Clone)]
struct AgentReplay {
    pos: Point,
    busy_until: f64,
    used: f64,
    stopped_at: Option<f64>,
}

/// Checks `plan` against `model`; its score, or every rule it breaks.
pub fn check_plan(model: &Model, plan: &Plan) -> Result<Score, Vec<String>> {
    let mut errs = Vec::new();
    let mut agents: Vec<AgentReplay> = model
        .agents
        .iter()
        .map(|a| AgentReplay {
            pos: a.start,
            busy_until: 0.0,
            used: 0.0,
            stopped_at: None,
        })
        .collect();
    let mut task_end: HashMap<usize, f64> = HashMap::new();
    let mut rescue_arrival: Option<f64> = None;
    let mut served = vec![false; model.help.len()];
    // Agents already on an emergency: one rescuer stays with one astronaut.
    let mut rescuers: Vec<usize> = Vec::new();
    let in_emergency: Vec<usize> = model
        .help
        .iter()
        .filter(|h| h.need == Need::Emergency)
        .map(|h| h.astronaut)
        .collect();
    let mut prev_start = f64::NEG_INFINITY;
    let mut makespan = 0.0f64;
    for (n, action) in plan.actions.iter().enumerate() {
        let at = format!("action {n} ({})", describe(action));
        let (start, end) = (action.start_s(), action.end_s());
        if !(start.is_finite() && end.is_finite() && start >= -TIME_TOL && end >= start - TIME_TOL)
        {
            errs.push(format!("{at}: times must be finite with 0 <= start <= end"));
            continue;
        }
        if start < prev_start - TIME_TOL {
            errs.push(format!("{at}: actions must be listed in order of start_s"));
        }
        prev_start = prev_start.max(start);
        makespan = makespan.max(end);
        let mut ix = Vec::new();
        for id in action.agents() {
            match model.agent_index(id) {
                None => errs.push(format!("{at}: unknown agent \"{id}\"")),
                Some(i) if ix.contains(&i) => {
                    errs.push(format!("{at}: agent \"{id}\" listed twice"))
                }
                Some(i) => ix.push(i),
            }
        }
        if ix.len() != action.agents().len() || ix.is_empty() {
            if ix.is_empty() {
                errs.push(format!("{at}: names no agent"));
            }
            continue;
        }
        for &i in &ix {
            let a = &model.agents[i];
            let r = &agents[i];
            if a.disabled {
                errs.push(format!(
                    "{at}: agent \"{}\" is disabled and cannot act",
                    a.id
                ));
            }
            if in_emergency.contains(&i) {
                errs.push(format!(
                    "{at}: astronaut \"{}\" is in an emergency and cannot act",
                    a.id
                ));
            }
            if let Some(t) = r.stopped_at {
                errs.push(format!(
                    "{at}: agent \"{}\" stays with the astronaut it rescued at {t:.3} s and takes no further action",
                    a.id
                ));
            }
            if start < r.busy_until - TIME_TOL {
                errs.push(format!(
                    "{at}: agent \"{}\" is still busy until {:.3} s",
                    a.id, r.busy_until
                ));
            }
        }
        match action {
            Action::Goto { to, .. } => {
                if ix.len() != 1 {
                    errs.push(format!("{at}: a goto moves exactly one agent"));
                }
                let i = ix[0];
                let dest = Point::from(*to);
                let d = agents[i].pos.distance(dest);
                travel(
                    model,
                    &mut agents[i],
                    i,
                    dest,
                    d,
                    start,
                    end,
                    &at,
                    &mut errs,
                );
            }
            Action::Rescue { target, .. } => {
                let i = ix[0];
                let Some(t) = model.agent_index(target) else {
                    errs.push(format!("{at}: unknown target \"{target}\""));
                    continue;
                };
                let Some(h) = model.help.iter().position(|h| h.astronaut == t) else {
                    errs.push(format!("{at}: \"{target}\" has no open help request"));
                    continue;
                };
                let helper = &model.agents[i];
                let ok = match model.help[h].need {
                    Need::Emergency => helper.life_support,
                    Need::Competence(c) => helper.competences & c == c,
                };
                if !ok || ix.len() != 1 {
                    errs.push(format!(
                        "{at}: \"{}\" cannot serve this help request",
                        helper.id
                    ));
                }
                if served[h] {
                    errs.push(format!(
                        "{at}: the help request of \"{target}\" is already served"
                    ));
                }
                served[h] = true;
                if model.help[h].need == Need::Emergency {
                    rescuers.push(i);
                }
                let dest = agents[t].pos;
                let d = agents[i].pos.distance(dest);
                travel(
                    model,
                    &mut agents[i],
                    i,
                    dest,
                    d,
                    start,
                    end,
                    &at,
                    &mut errs,
                );
                if model.help[h].need == Need::Emergency {
                    agents[i].stopped_at = Some(end);
                    rescue_arrival = Some(rescue_arrival.map_or(end, |r: f64| r.min(end)));
                }
            }
            Action::Execute { task, .. } | Action::Cooperate { task, .. } => {
                check_task(
                    model,
                    &mut agents,
                    &ix,
                    action,
                    task,
                    &mut task_end,
                    &at,
                    &mut errs,
                );
            }
        }
    }
    for (h, help) in model.help.iter().enumerate() {
        if help.need == Need::Emergency
            && !served[h]
            && let Some(r) = possible_rescuer(model, help.astronaut, &rescuers)
        {
            errs.push(format!(
                "the emergency of \"{}\" is not served by any rescue action, though \"{r}\" could reach it",
                model.agents[help.astronaut].id
            ));
        }
    }
    for (i, r) in agents.iter().enumerate() {
        let a = &model.agents[i];
        if r.used > a.energy + ENERGY_TOL {
            errs.push(format!(
                "agent \"{}\" needs {:.3} energy but has {:.3}",
                a.id, r.used, a.energy
            ));
        }
    }
    let value: f64 = task_end.keys().map(|&t| model.tasks[t].value).sum();
    summary_checks(
        plan,
        task_end.len(),
        value,
        makespan,
        rescue_arrival,
        &mut errs,
    );
    if errs.is_empty() {
        Ok(Score {
            rescue_arrival_s: rescue_arrival,
            value,
            makespan_s: makespan,
        })
    } else {
        Err(errs)
    }
}

/// An enabled agent with life support, not already rescuing someone, that has the
/// energy to reach `astronaut`.
fn possible_rescuer<'m>(model: &'m Model, astronaut: usize, rescuers: &[usize]) -> Option<&'m str> {
    let target = model.agents[astronaut].start;
    model
        .agents
        .iter()
        .enumerate()
        .filter(|&(i, a)| i != astronaut && a.life_support && !a.disabled)
        .filter(|(i, _)| !rescuers.contains(i))
        .filter(|&(i, _)| {
            !model
                .help
                .iter()
                .any(|h| h.astronaut == i && h.need == Need::Emergency)
        })
        .find(|(_, a)| a.travel_energy(a.start.distance(target)) <= a.energy + ENERGY_TOL)
        .map(|(_, a)| a.id.as_str())
}

fn describe(action: &Action) -> String {
    let kind = match action {
        Action::Goto { .. } => "goto",
        Action::Execute { .. } => "execute",
        Action::Cooperate { .. } => "cooperate",
        Action::Rescue { .. } => "rescue",
    };
    format!("{kind} by {}", action.agents().join("+"))
}

#[allow(clippy::too_many_arguments)]
fn travel(
    model: &Model,
    r: &mut AgentReplay,
    i: usize,
    dest: Point,
    d: f64,
    start: f64,
    end: f64,
    at: &str,
    errs: &mut Vec<String>,
) {
    let agent = &model.agents[i];
    let need = agent.travel_s(d);
    if end - start < need - TIME_TOL {
        errs.push(format!(
            "{at}: traversing {d:.3} m at {:.3} m/s takes {need:.3} s, not {:.3} s",
            agent.speed_mps,
            end - start
        ));
    }
    r.used += agent.travel_energy(d);
    r.pos = dest;
    r.busy_until = end;
}

#[allow(clippy::too_many_arguments)]
fn check_task(
    model: &Model,
    agents: &mut [AgentReplay],
    ix: &[usize],
    action: &Action,
    task_id: &str,
    task_end: &mut HashMap<usize, f64>,
    at: &str,
    errs: &mut Vec<String>,
) {
    let Some(t) = model.task_index(task_id) else {
        errs.push(format!("{at}: unknown task \"{task_id}\""));
        return;
    };
    let task = &model.tasks[t];
    let (start, end) = (action.start_s(), action.end_s());
    match action {
        Action::Execute { .. } if ix.len() != 1 => errs.push(format!(
            "{at}: an execute action has exactly one agent; use cooperate"
        )),
        Action::Cooperate { .. } if ix.len() < 2 => errs.push(format!(
            "{at}: a cooperate action needs two or more agents; use execute"
        )),
        _ => {}
    }
    if task.already_done {
        errs.push(format!(
            "{at}: task \"{task_id}\" is already done (state.done)"
        ));
    }
    if task_end.contains_key(&t) {
        errs.push(format!("{at}: task \"{task_id}\" is done twice"));
    }
    let cover = ix.iter().fold(0, |m, &i| m | model.agents[i].competences);
    if cover & task.competences != task.competences {
        errs.push(format!(
            "{at}: the agents lack {} for task \"{task_id}\"",
            model.competence_list(task.competences & !cover)
        ));
    }
    if end - start < task.duration_s - TIME_TOL {
        errs.push(format!(
            "{at}: task \"{task_id}\" lasts {:.3} s, not {:.3} s",
            task.duration_s,
            end - start
        ));
    }
    for &p in &task.after {
        let pred = &model.tasks[p];
        if pred.already_done {
            continue;
        }
        match task_end.get(&p) {
            None => errs.push(format!(
                "{at}: task \"{task_id}\" needs \"{}\" done before it starts",
                pred.id
            )),
            Some(&e) if e > start + TIME_TOL => errs.push(format!(
                "{at}: task \"{task_id}\" starts at {start:.3} s before \"{}\" ends at {e:.3} s",
                pred.id
            )),
            Some(_) => {}
        }
    }
    for &i in ix {
        let r = &mut agents[i];
        if r.pos.distance(task.position) > 1e-6 {
            errs.push(format!(
                "{at}: agent \"{}\" is not at the position of task \"{task_id}\"",
                model.agents[i].id
            ));
        }
        r.used += task.energy;
        r.busy_until = end;
    }
    task_end.insert(t, end);
}

fn summary_checks(
    plan: &Plan,
    tasks_done: usize,
    value: f64,
    makespan: f64,
    rescue: Option<f64>,
    errs: &mut Vec<String>,
) {
    if plan.tasks_done != tasks_done {
        errs.push(format!(
            "tasks_done says {} but the actions do {tasks_done}",
            plan.tasks_done
        ));
    }
    if (plan.value - value).abs() > 1e-6 {
        errs.push(format!(
            "value says {} but the tasks done are worth {value}",
            plan.value
        ));
    }
    if (plan.makespan_s - makespan).abs() > 1e-3 {
        errs.push(format!(
            "makespan_s says {} but the last action ends at {makespan:.6}",
            plan.makespan_s
        ));
    }
    let same_rescue = match (plan.rescue_arrival_s, rescue) {
        (None, None) => true,
        (Some(a), Some(b)) => (a - b).abs() <= 1e-3,
        _ => false,
    };
    if !same_rescue {
        errs.push(format!(
            "rescue_arrival_s says {:?} but the rescue actions give {rescue:?}",
            plan.rescue_arrival_s
        ));
    }
}

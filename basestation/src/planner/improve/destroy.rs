//! Destroy operators of the large-neighbourhood search: which planned tasks to take
//! out so that the repair can put them back better.
//!
//! Related removals follow Shaw (1998) and Ropke & Pisinger (2006): tasks near a seed
//! task in space or in time are likely to be exchanged usefully, so they go together.
//! Taking a task out also takes out every planned task that waits for it through
//! `after`, so the plan stays closed under precedence.

use crate::planner::improve::solution::{Context, ORIGIN, Solution};
use crate::planner::rng::SplitMix64;

/// How tasks are chosen for removal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Destroy {
    /// Uniformly at random.
    Random,
    /// Close in space to a random seed task.
    Place,
    /// Close in time to a random seed task.
    Time,
    /// A stretch of one agent's route.
    Agent,
    /// Tasks of the critical chain: the last task to end, the task that fixed its
    /// start, and so on back; then tasks near them.
    Critical,
    /// The tasks whose members travel the longest detour for them.
    Detour,
    /// Close in space to a task the plan leaves out (see [`room_for`]), which the
    /// repair then inserts before the tasks taken out: value before makespan.
    Room,
}

impl Destroy {
    /// Every operator, in the order of the adaptive weights.
    pub const ALL: [Destroy; 7] = [
        Destroy::Random,
        Destroy::Place,
        Destroy::Time,
        Destroy::Agent,
        Destroy::Critical,
        Destroy::Detour,
        Destroy::Room,
    ];
}

/// How strongly the related removals prefer the most related task (Ropke & Pisinger's
/// determinism parameter p: rank = u^p of the list).
const DETERMINISM: i32 = 3;

/// Takes about `q` tasks out of `sol` (more when dependants follow them) and returns
/// every task taken out, prerequisites before dependants. Times are stale afterwards.
pub(crate) fn destroy(
    ctx: &Context<'_>,
    sol: &mut Solution,
    op: Destroy,
    q: usize,
    rng: &mut SplitMix64,
) -> Vec<usize> {
    let planned = sol.planned_tasks();
    if planned.is_empty() || q == 0 {
        return Vec::new();
    }
    let q = q.min(planned.len());
    let chosen = match op {
        Destroy::Random => random(&planned, q, rng),
        Destroy::Place => {
            let seed = planned[rng.below(planned.len())];
            let at = ctx.model.tasks[seed].position;
            related(&planned, q, rng, |t| {
                ctx.model.tasks[t].position.distance(at)
            })
        }
        Destroy::Time => {
            let seed = planned[rng.below(planned.len())];
            let (s, e) = (sol.timing.start[seed], sol.timing.end[seed]);
            related(&planned, q, rng, |t| {
                (sol.timing.start[t] - s).abs() + (sol.timing.end[t] - e).abs()
            })
        }
        Destroy::Agent => {
            let busy: Vec<usize> = (0..sol.routes.len())
                .filter(|&m| !sol.routes[m].is_empty())
                .collect();
            stretch(&sol.routes[busy[rng.below(busy.len())]], q, rng)
        }
        Destroy::Critical => critical(ctx, sol, &planned, q, rng),
        Destroy::Detour => {
            let cost: Vec<f64> = (0..sol.coalition.len())
                .map(|t| detour(ctx, sol, t))
                .collect();
            related(&planned, q, rng, |t| -cost[t])
        }
        Destroy::Room => {
            let seed = room_for(ctx, sol, rng).unwrap_or(planned[rng.below(planned.len())]);
            return near(ctx, sol, seed, q, rng);
        }
    };
    take_out(ctx, sol, chosen)
}

/// A task the plan leaves out whose prerequisites it does, at random: the task
/// [`Destroy::Room`] makes room for. `None` when there is none.
pub(crate) fn room_for(ctx: &Context<'_>, sol: &Solution, rng: &mut SplitMix64) -> Option<usize> {
    let left_out: Vec<usize> = (ctx.plannable.iter().copied())
        .filter(|&t| sol.coalition[t] == 0 && sol.prerequisites_met(ctx, t))
        .collect();
    (!left_out.is_empty()).then(|| left_out[rng.below(left_out.len())])
}

/// Takes about `q` planned tasks close in space to `seed` out of `sol`, as
/// [`destroy`] does.
pub(crate) fn near(
    ctx: &Context<'_>,
    sol: &mut Solution,
    seed: usize,
    q: usize,
    rng: &mut SplitMix64,
) -> Vec<usize> {
    let planned = sol.planned_tasks();
    let at = ctx.model.tasks[seed].position;
    let chosen = related(&planned, q.min(planned.len()), rng, |t| {
        ctx.model.tasks[t].position.distance(at)
    });
    take_out(ctx, sol, chosen)
}

/// Up to `q` tasks of the critical chain, then tasks close to a random one of them.
fn critical(
    ctx: &Context<'_>,
    sol: &Solution,
    planned: &[usize],
    q: usize,
    rng: &mut SplitMix64,
) -> Vec<usize> {
    let last = planned.iter().copied().max_by(|&a, &b| {
        sol.timing.end[a]
            .total_cmp(&sol.timing.end[b])
            .then(b.cmp(&a))
    });
    let mut chain = Vec::new();
    let mut at = last;
    while let Some(t) = at.filter(|&t| t != usize::MAX && chain.len() < planned.len()) {
        chain.push(t);
        at = Some(sol.timing.cause[t]);
    }
    let mut out = if chain.len() > q {
        random(&chain, q, rng)
    } else {
        chain
    };
    if out.len() < q && !out.is_empty() {
        let seed = ctx.model.tasks[out[rng.below(out.len())]].position;
        let rest: Vec<usize> = planned
            .iter()
            .copied()
            .filter(|t| !out.contains(t))
            .collect();
        let more = related(&rest, q - out.len(), rng, |t| {
            ctx.model.tasks[t].position.distance(seed)
        });
        out.extend(more);
    }
    out
}

/// `q` distinct tasks of `planned` at random.
fn random(planned: &[usize], q: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let mut pool = planned.to_vec();
    for i in 0..q {
        let j = i + rng.below(pool.len() - i);
        pool.swap(i, j);
    }
    pool.truncate(q);
    pool
}

/// `q` tasks of `planned`, mostly those of lowest `distance`, with randomised ranks.
fn related(
    planned: &[usize],
    q: usize,
    rng: &mut SplitMix64,
    distance: impl Fn(usize) -> f64,
) -> Vec<usize> {
    let mut ranked: Vec<(f64, usize)> = planned.iter().map(|&t| (distance(t), t)).collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out = Vec::with_capacity(q);
    while out.len() < q && !ranked.is_empty() {
        let u = rng.next_f64().powi(DETERMINISM);
        let k = ((u * ranked.len() as f64) as usize).min(ranked.len() - 1);
        out.push(ranked.remove(k).1);
    }
    out
}

/// A random stretch of `q` consecutive tasks of `route` (all of it when shorter).
fn stretch(route: &[usize], q: usize, rng: &mut SplitMix64) -> Vec<usize> {
    if route.len() <= q {
        return route.to_vec();
    }
    let from = rng.below(route.len() - q + 1);
    route[from..from + q].to_vec()
}

/// The extra travel time the members of `t` spend to visit it, plus their wait there.
fn detour(ctx: &Context<'_>, sol: &Solution, t: usize) -> f64 {
    let c = sol.coalition[t];
    if c == 0 {
        return 0.0;
    }
    let model = ctx.model;
    let mut cost = 0.0;
    for m in crate::planner::model::members(c) {
        let route = &sol.routes[m];
        let Some(i) = route.iter().position(|&x| x == t) else {
            continue;
        };
        let (prev, free) = match i.checked_sub(1).map(|j| route[j]) {
            Some(p) => (p, sol.timing.end[p]),
            None => (ORIGIN, ctx.free_at_origin(m)),
        };
        let agent = &model.agents[m];
        let d_in = ctx.distance(m, prev, t);
        let (out, skip) = route.get(i + 1).map_or((0.0, 0.0), |&n| {
            (ctx.distance(m, t, n), ctx.distance(m, prev, n))
        });
        let arrival = free + agent.travel_s(d_in);
        cost += agent.travel_s(d_in + out - skip) + (sol.timing.start[t] - arrival);
    }
    cost
}

/// Removes `chosen` and every planned task that depends on one of them, returning
/// them all in an order that puts prerequisites first.
fn take_out(ctx: &Context<'_>, sol: &mut Solution, chosen: Vec<usize>) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::with_capacity(chosen.len());
    let mut stack = chosen;
    while let Some(t) = stack.pop() {
        if sol.coalition[t] == 0 {
            continue;
        }
        sol.remove(t);
        out.push(t);
        stack.extend(
            ctx.dependants[t]
                .iter()
                .copied()
                .filter(|&d| sol.coalition[d] != 0),
        );
    }
    out.sort_by_key(|&t| ctx.model.tasks[t].order);
    out
}

//! Shortening one agent's route at a fixed set of tasks, by 2-opt and by moving single
//! tasks (Lin 1965; Or 1976).
//!
//! An agent's energy depends only on the order of its own route (travel plus each
//! task's own energy), not on when the others get anywhere. On an energy-limited case
//! a shorter route is room for one more task, which is worth more than any makespan:
//! the improvement phase shortens routes and then tries the left-out tasks again.
//! Timing is not looked at here; the forward pass decides whether the new order still
//! works with the other routes (coalitions arriving together, prerequisites first).

use crate::planner::improve::solution::{Context, ORIGIN};

/// Improving passes over one route before it stops: each pass is quadratic in the
/// route's length, and a few passes find nearly all of what a full descent would.
const MAX_PASSES: usize = 6;
/// Gain below which a move is not worth making, m.
const MIN_GAIN_M: f64 = 1e-6;

/// Whether agent `m` can do `route` travelling less; when it can, the shorter order
/// is left in `path[1..]` (`path[0]` is the agent's origin).
pub(crate) fn shorten(ctx: &Context<'_>, m: usize, route: &[usize], path: &mut Vec<usize>) -> bool {
    if route.len() < 2 {
        return false;
    }
    path.clear();
    path.push(ORIGIN);
    path.extend_from_slice(route);
    let d = |a: usize, b: usize| ctx.distance(m, a, b);
    let mut changed = false;
    for _ in 0..MAX_PASSES {
        let improved = two_opt(path, &d) | relocate(path, &d);
        changed |= improved;
        if !improved {
            break;
        }
    }
    changed
}

/// One first-improvement pass of 2-opt over an open path from `path[0]`; true when it
/// reversed a stretch.
fn two_opt(path: &mut [usize], d: &impl Fn(usize, usize) -> f64) -> bool {
    let n = path.len() - 1;
    let mut improved = false;
    for i in 1..n {
        for j in i + 1..=n {
            let (before_out, after_out) = if j < n {
                (d(path[j], path[j + 1]), d(path[i], path[j + 1]))
            } else {
                (0.0, 0.0)
            };
            let before = d(path[i - 1], path[i]) + before_out;
            let after = d(path[i - 1], path[j]) + after_out;
            if after < before - MIN_GAIN_M {
                path[i..=j].reverse();
                improved = true;
            }
        }
    }
    improved
}

/// One first-improvement pass moving single tasks elsewhere in the path; true when
/// one moved.
fn relocate(path: &mut Vec<usize>, d: &impl Fn(usize, usize) -> f64) -> bool {
    let mut improved = false;
    for i in 1..path.len() {
        let x = path.remove(i);
        // Putting x back where it was costs what taking it out saved.
        let cost_at = |path: &[usize], k: usize| {
            let a = path[k - 1];
            d(a, x) + path.get(k).map_or(0.0, |&b| d(x, b) - d(a, b))
        };
        let mut best = (cost_at(path, i), i);
        for k in 1..=path.len() {
            let cost = cost_at(path, k);
            if cost < best.0 - MIN_GAIN_M {
                best = (cost, k);
            }
        }
        path.insert(best.1, x);
        improved |= best.1 != i;
    }
    improved
}

#[cfg(test)]
mod tests {
    use super::*;

    fn length(path: &[usize], d: &impl Fn(usize, usize) -> f64) -> f64 {
        path.windows(2).map(|w| d(w[0], w[1])).sum()
    }

    /// Points on a line: the shortest open path from the origin visits them in order.
    #[test]
    fn two_opt_and_relocate_straighten_a_path_along_a_line() {
        let x: [f64; 6] = [0.0, 5.0, 1.0, 4.0, 2.0, 3.0];
        let d = |a: usize, b: usize| (x[a] - x[b]).abs();
        let mut path = vec![0, 1, 2, 3, 4, 5];
        let before = length(&path, &d);
        while two_opt(&mut path, &d) | relocate(&mut path, &d) {}
        assert_eq!(path, [0, 2, 4, 5, 3, 1]);
        assert!(length(&path, &d) < before);
        assert_eq!(length(&path, &d), 5.0);
    }

    #[test]
    fn a_shortest_path_is_left_alone() {
        let x: [f64; 4] = [0.0, 1.0, 2.0, 3.0];
        let d = |a: usize, b: usize| (x[a] - x[b]).abs();
        let mut path = vec![0, 1, 2, 3];
        assert!(!two_opt(&mut path, &d));
        assert!(!relocate(&mut path, &d));
        assert_eq!(path, [0, 1, 2, 3]);
    }
}

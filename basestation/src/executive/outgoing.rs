//! Messages to agents, finite by construction (`spec/protocol.md`: every number on the
//! wire is checked to be finite before it is sent). The text framing cannot spell a
//! NaN or an infinity and closes the link on one; the binary framing's decoders drop
//! the frame. So every real the executive sends goes through here: a goal that is not
//! a usable point is refused, and a schedule's times and places are clamped to ranges
//! a mission can mean.

use protocol::{ActionKind, ScheduledAction, ToAgent};

/// Latest time a schedule shows, mission s (about 116 days): past the longest
/// mission a scenario can describe, and short enough in the text framing's three
/// decimals for a whole schedule to fit one frame.
pub const MAX_SCHEDULE_S: f64 = 1.0e7;

/// Farthest coordinate sent or accepted from an agent, m: the scenario's bound on
/// positions (`basestation/PLANNER.md`), so a re-plan never starts off the map.
pub const MAX_COORD_M: f64 = crate::planner::scenario::POSITION_M.max;

/// A Goto to `to`, or `None` when `to` is not a point of the map (not finite, or
/// beyond [`MAX_COORD_M`]): clamping a goal would send the agent somewhere else.
pub fn goto(to: [f64; 2]) -> Option<ToAgent> {
    let usable = |v: f64| v.is_finite() && v.abs() <= MAX_COORD_M;
    (usable(to[0]) && usable(to[1])).then(|| ToAgent::Goto {
        x: to[0] as f32,
        y: to[1] as f32,
    })
}

/// One entry of an agent's schedule, its place and times clamped to what can be
/// shown: a time to `0..=MAX_SCHEDULE_S`, a coordinate to `±MAX_COORD_M` (NaN to 0).
pub fn scheduled(
    kind: ActionKind,
    task: Option<u32>,
    at: [f64; 2],
    start_s: f64,
    end_s: f64,
) -> ScheduledAction {
    ScheduledAction {
        kind,
        task,
        x: clamp(at[0], -MAX_COORD_M, MAX_COORD_M),
        y: clamp(at[1], -MAX_COORD_M, MAX_COORD_M),
        start_s: clamp(start_s, 0.0, MAX_SCHEDULE_S),
        end_s: clamp(end_s, 0.0, MAX_SCHEDULE_S),
    }
}

/// `v` within `lo..=hi` as an `f32` (both bounds are exact in `f32`'s range), NaN as 0.
fn clamp(v: f64, lo: f64, hi: f64) -> f32 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(lo, hi) as f32
    }
}

#[cfg(test)]
mod tests {
    use protocol::FiniteValues;

    use super::*;

    #[test]
    fn a_goal_that_is_no_point_of_the_map_is_refused_rather_than_sent() {
        assert_eq!(goto([1.5, -2.0]), Some(ToAgent::Goto { x: 1.5, y: -2.0 }));
        for bad in [f64::NAN, f64::INFINITY, 1e39, -2.0 * MAX_COORD_M] {
            assert_eq!(goto([bad, 0.0]), None, "{bad}");
            assert_eq!(goto([0.0, bad]), None, "{bad}");
        }
    }

    #[test]
    fn schedule_entries_are_finite_whatever_they_are_given() {
        for v in [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            3.0,
        ] {
            let entry = scheduled(ActionKind::Goto, None, [v, v], v, v);
            let message = ToAgent::Schedule {
                actions: heapless::Vec::from_slice(std::slice::from_ref(&entry)).expect("one fits"),
            };
            assert!(message.is_finite(), "{v}: {message:?}");
            assert!(entry.start_s >= 0.0 && f64::from(entry.end_s) <= MAX_SCHEDULE_S);
        }
        let kept = scheduled(ActionKind::Execute, Some(3), [4.0, 5.0], 6.0, 7.5);
        assert_eq!(
            (kept.x, kept.y, kept.start_s, kept.end_s),
            (4.0, 5.0, 6.0, 7.5)
        );
    }
}

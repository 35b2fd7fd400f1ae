//! What the mission looked like so far, which a snapshot alone does not say: the path
//! each agent actually drove, its energy over time, and every step it has finished
//! with its planned and actual times (thesis Figures 4.5, 4.6 and 7.2). Built from the
//! executive's snapshots, and bounded: a long mission thins its oldest detail instead
//! of growing without end.

use std::collections::VecDeque;

use serde::Serialize;

use crate::executive::Snapshot;
use crate::executive::state::{Step, StepKind};

/// Points kept per agent path.
pub const TRAIL_POINTS: usize = 400;
/// A path point is kept when the agent has moved this far from the last one, m.
pub const TRAIL_STEP_M: f64 = 0.05;
/// Energy samples kept per agent.
pub const ENERGY_SAMPLES: usize = 400;
/// Finished steps kept per agent.
pub const STEPS_KEPT: usize = 200;

/// A bounded path of poses `[x, y, heading]`: a pose is kept when it is far enough
/// from the last, and when the path is full every second pose is dropped, so the
/// whole path stays at half the detail rather than losing its start.
#[derive(Debug, Clone, PartialEq)]
pub struct Trail {
    poses: Vec<[f64; 3]>,
    cap: usize,
    min_step_m: f64,
}

impl Trail {
    /// An empty path of at most `cap` poses (at least 2).
    pub fn new(cap: usize, min_step_m: f64) -> Self {
        Self {
            poses: Vec::new(),
            cap: cap.max(2),
            min_step_m,
        }
    }

    /// Adds `pose` if it moved far enough from the last one; a pose in place only
    /// turns the last one to its heading. Returns whether a pose was added.
    pub fn push(&mut self, pose: [f64; 3]) -> bool {
        if !pose.iter().all(|v| v.is_finite()) {
            return false;
        }
        if let Some(last) = self.poses.last_mut()
            && (last[0] - pose[0]).hypot(last[1] - pose[1]) < self.min_step_m
        {
            last[2] = pose[2];
            return false;
        }
        if self.poses.len() == self.cap {
            thin(&mut self.poses);
        }
        self.poses.push(pose);
        true
    }

    /// The poses, oldest first.
    pub fn poses(&self) -> &[[f64; 3]] {
        &self.poses
    }
}

/// Drops every second element, keeping the first and the last.
fn thin<T: Copy>(v: &mut Vec<T>) {
    let n = v.len();
    let Some(&last) = v.last() else { return };
    let mut i = 0usize;
    v.retain(|_| {
        let keep = i.is_multiple_of(2);
        i += 1;
        keep
    });
    // An even length puts the last element at an odd index, just dropped.
    if n.is_multiple_of(2) {
        v.push(last);
    }
}

/// A bounded time series `(mission s, value)`, thinned like a [`Trail`].
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    points: Vec<[f64; 2]>,
    cap: usize,
    min_dt_s: f64,
}

impl Series {
    /// An empty series of at most `cap` samples at least `min_dt_s` apart.
    pub fn new(cap: usize, min_dt_s: f64) -> Self {
        Self {
            points: Vec::new(),
            cap: cap.max(2),
            min_dt_s,
        }
    }

    /// Adds a sample when enough time has passed since the last one.
    pub fn push(&mut self, t_s: f64, v: f64) {
        if !(t_s.is_finite() && v.is_finite()) {
            return;
        }
        if let Some(last) = self.points.last()
            && t_s - last[0] < self.min_dt_s
        {
            return;
        }
        if self.points.len() == self.cap {
            thin(&mut self.points);
        }
        self.points.push([t_s, v]);
    }

    /// The samples, oldest first.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }
}

/// One step as planned and as it went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepRecord {
    /// What it was.
    #[serde(flatten)]
    pub kind: StepKind,
    /// Planned start, mission s.
    pub planned_start_s: f64,
    /// Planned end, mission s.
    pub planned_end_s: f64,
    /// When it was sent, mission s.
    pub actual_start_s: Option<f64>,
    /// When it ended, mission s; `None` while under way or to come.
    pub actual_end_s: Option<f64>,
}

impl StepRecord {
    /// A step still to come.
    pub fn planned(step: &Step) -> Self {
        Self {
            kind: step.kind.clone(),
            planned_start_s: step.planned_start_s,
            planned_end_s: step.planned_end_s,
            actual_start_s: None,
            actual_end_s: None,
        }
    }
}

/// One agent's past.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentHistory {
    /// The agent whose past it is.
    pub id: String,
    /// The path driven.
    pub trail: Trail,
    /// Reported energy over mission time.
    pub energy: Series,
    /// Finished steps, oldest first.
    pub done: VecDeque<StepRecord>,
    /// The step under way as first seen.
    pub current: Option<StepRecord>,
}

/// Every agent's past, fed one snapshot at a time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct History {
    agents: Vec<AgentHistory>,
}

impl History {
    /// An empty history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes in a snapshot.
    pub fn observe(&mut self, s: &Snapshot) {
        for view in &s.agents {
            let k = match self.agents.iter().position(|a| a.id == view.id) {
                Some(k) => k,
                None => {
                    self.agents.push(AgentHistory {
                        id: view.id.to_string(),
                        trail: Trail::new(TRAIL_POINTS, TRAIL_STEP_M),
                        energy: Series::new(ENERGY_SAMPLES, 0.25),
                        done: VecDeque::new(),
                        current: None,
                    });
                    self.agents.len() - 1
                }
            };
            let a = &mut self.agents[k];
            a.trail
                .push([view.position[0], view.position[1], view.heading]);
            a.energy.push(s.mission_s, view.energy);
            // A step is the same while its kind is: a re-plan that keeps the step
            // under way moves its planned times, not its actual start.
            let now = view.current.as_ref();
            let same = match (&a.current, now) {
                (Some(old), Some((step, _))) => old.kind == step.kind,
                (None, None) => true,
                _ => false,
            };
            if same {
                if let (Some(old), Some((step, _))) = (a.current.as_mut(), now) {
                    old.planned_start_s = step.planned_start_s;
                    old.planned_end_s = step.planned_end_s;
                }
                continue;
            }
            if let Some(mut old) = a.current.take() {
                old.actual_end_s = Some(s.mission_s);
                if a.done.len() == STEPS_KEPT {
                    a.done.pop_front();
                }
                a.done.push_back(old);
            }
            a.current = now.map(|(step, started_s)| StepRecord {
                actual_start_s: Some(*started_s),
                ..StepRecord::planned(step)
            });
        }
    }

    /// The past of agent `id`.
    pub fn agent(&self, id: &str) -> Option<&AgentHistory> {
        self.agents.iter().find(|a| a.id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_trail_keeps_its_first_and_latest_pose_at_half_the_detail() {
        let mut t = Trail::new(10, 0.05);
        for i in 0..10 {
            assert!(t.push([f64::from(i), 0.0, 0.0]));
        }
        assert_eq!(t.poses().len(), 10);
        t.push([10.0, 0.0, 0.5]);
        let xs: Vec<f64> = t.poses().iter().map(|p| p[0]).collect();
        assert!(xs.len() <= 10, "bounded: {xs:?}");
        assert_eq!(xs.first(), Some(&0.0));
        assert_eq!(xs.last(), Some(&10.0));
        assert!(
            xs.contains(&9.0),
            "the pose before the newest stays: {xs:?}"
        );
        for _ in 0..1000 {
            let x = t.poses().last().unwrap()[0] + 1.0;
            t.push([x, 0.0, 0.0]);
        }
        assert!(t.poses().len() <= 10);
        assert_eq!(t.poses()[0][0], 0.0);
    }

    #[test]
    fn standing_still_turns_the_last_pose_instead_of_adding_one() {
        let mut t = Trail::new(10, 0.05);
        t.push([1.0, 1.0, 0.0]);
        assert!(!t.push([1.01, 1.0, 1.5]));
        assert_eq!(t.poses(), &[[1.0, 1.0, 1.5]]);
        assert!(!t.push([f64::NAN, 0.0, 0.0]));
    }

    #[test]
    fn a_series_takes_samples_no_closer_than_its_spacing_and_stays_bounded() {
        let mut s = Series::new(8, 0.5);
        s.push(0.0, 10.0);
        s.push(0.1, 9.0);
        s.push(0.6, 8.0);
        assert_eq!(s.points(), &[[0.0, 10.0], [0.6, 8.0]]);
        for i in 0..100 {
            s.push(1.0 + f64::from(i), 1.0);
        }
        assert!(s.points().len() <= 8);
        assert_eq!(s.points()[0], [0.0, 10.0]);
        assert_eq!(s.points().last().map(|p| p[0]), Some(100.0));
    }
}

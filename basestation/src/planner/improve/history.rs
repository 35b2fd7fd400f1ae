//! The record of how the best plan improved during one planning call.

use serde::{Deserialize, Serialize};

/// One improvement of the best plan: when it was found and how good it was.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Improvement {
    /// Time since the planning call started, ms.
    pub elapsed_ms: f64,
    /// Tasks the plan does.
    pub tasks_done: usize,
    /// Their total value.
    pub value: f64,
    /// The plan's makespan, s.
    pub makespan_s: f64,
}

impl Improvement {
    /// The spec's comparison score for plotting quality against time: value plus
    /// `(upper - makespan) / (upper - lower)`, where upper and lower are the longest
    /// and shortest makespans in `history` at the same value (1 when they are equal).
    pub fn quality(&self, history: &[Improvement]) -> f64 {
        let same = history
            .iter()
            .filter(|i| (i.value - self.value).abs() < 1e-9)
            .map(|i| i.makespan_s);
        let (lower, upper) = same.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), m| {
            (lo.min(m), hi.max(m))
        });
        let fraction = if upper - lower > 1e-9 {
            (upper - self.makespan_s) / (upper - lower)
        } else {
            1.0
        };
        self.value + fraction
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(value: f64, makespan_s: f64) -> Improvement {
        Improvement {
            elapsed_ms: 0.0,
            tasks_done: value as usize,
            value,
            makespan_s,
        }
    }

    #[test]
    fn quality_ranks_value_first_and_makespan_within_the_same_value() {
        let h = [at(3.0, 50.0), at(3.0, 40.0), at(3.0, 30.0), at(4.0, 90.0)];
        let q: Vec<f64> = h.iter().map(|i| i.quality(&h)).collect();
        assert_eq!(q[..3], [3.0, 3.5, 4.0]);
        // The only plan of value 4 is the best seen at that value.
        assert_eq!(q[3], 5.0);
    }
}

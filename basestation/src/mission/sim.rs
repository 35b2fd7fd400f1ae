//! How simulated agents behave (thesis 4.1.1-4.1.2): the `[sim]` block of a mission.

use serde::Deserialize;

/// Simulated agents' randomness and scripted events.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed; each agent derives its own stream from it and its id.
    pub seed: u64,
    /// Standard deviation of the speed factor drawn at each perturbation (thesis
    /// 4.1.1: Gaussian speed perturbations at random times), as a fraction of speed.
    pub speed_sigma: f64,
    /// Mean rate of speed perturbations, per mission second.
    pub perturbation_rate_hz: f64,
    /// Standard deviation of a task's time, as a fraction of the expected time.
    pub duration_sigma: f64,
    /// A task whose drawn time exceeds this multiple of the expected time fails.
    pub failure_threshold: f64,
    /// Chance that a task fails whatever its time (thesis 4.1.2: a random number
    /// compared with a threshold), 0..=1.
    pub failure_probability: f64,
    /// Update rate, per wall second (thesis: 30 Hz).
    pub update_hz: f64,
    /// Probability that a simulated astronaut approves a result.
    pub approval_yes_probability: f64,
    /// Mission seconds a simulated astronaut takes to answer an approval request
    /// (the demo with its web UI waits longer, so a person can answer on the panel).
    pub answer_delay_s: f64,
    /// Random emergencies per astronaut per mission hour.
    pub emergency_rate_per_hour: f64,
    /// Random tool-help requests per astronaut per mission hour.
    pub tool_help_rate_per_hour: f64,
    /// Random departures from the plan per astronaut per mission hour.
    pub leave_rate_per_hour: f64,
    /// Scripted events, for demonstrations and tests.
    #[serde(rename = "event")]
    pub events: Vec<SimEvent>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            speed_sigma: 0.1,
            perturbation_rate_hz: 0.1,
            duration_sigma: 0.1,
            failure_threshold: 1.5,
            failure_probability: 0.0,
            update_hz: 30.0,
            approval_yes_probability: 1.0,
            answer_delay_s: 1.0,
            emergency_rate_per_hour: 0.0,
            tool_help_rate_per_hour: 0.0,
            leave_rate_per_hour: 0.0,
            events: Vec::new(),
        }
    }
}

/// A scripted event of one simulated agent.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimEvent {
    /// The simulated agent the event happens to.
    pub agent: String,
    /// Mission time of the event, s.
    pub at_s: f64,
    /// What happens.
    pub kind: SimEventKind,
}

/// What a scripted event does.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SimEventKind {
    /// An astronaut asks for emergency help.
    Emergency,
    /// An astronaut asks for an agent with this competence.
    ToolHelp(String),
    /// An astronaut cancels the help request.
    CancelHelp,
    /// An astronaut leaves the plan.
    Leave,
    /// The agent's next task fails.
    FailNextTask,
    /// The agent goes silent (crashes) and never comes back.
    Die,
}

impl SimConfig {
    /// Checks every value; the error names the key.
    pub fn check(&self) -> Result<(), (String, String)> {
        let fractions = [
            ("sim.speed_sigma", self.speed_sigma, 0.0, 1.0),
            ("sim.duration_sigma", self.duration_sigma, 0.0, 1.0),
            (
                "sim.approval_yes_probability",
                self.approval_yes_probability,
                0.0,
                1.0,
            ),
            (
                "sim.perturbation_rate_hz",
                self.perturbation_rate_hz,
                0.0,
                100.0,
            ),
            ("sim.failure_threshold", self.failure_threshold, 1.0, 100.0),
            (
                "sim.failure_probability",
                self.failure_probability,
                0.0,
                1.0,
            ),
            ("sim.update_hz", self.update_hz, 0.1, 1000.0),
            ("sim.answer_delay_s", self.answer_delay_s, 0.0, 3600.0),
            (
                "sim.emergency_rate_per_hour",
                self.emergency_rate_per_hour,
                0.0,
                3600.0,
            ),
            (
                "sim.tool_help_rate_per_hour",
                self.tool_help_rate_per_hour,
                0.0,
                3600.0,
            ),
            (
                "sim.leave_rate_per_hour",
                self.leave_rate_per_hour,
                0.0,
                3600.0,
            ),
        ];
        for (key, v, lo, hi) in fractions {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err((key.into(), format!("must be between {lo} and {hi}")));
            }
        }
        for (i, e) in self.events.iter().enumerate() {
            if !(e.at_s.is_finite() && e.at_s >= 0.0) {
                return Err((
                    format!("sim.event[{i}].at_s"),
                    "must be a mission time >= 0".into(),
                ));
            }
        }
        Ok(())
    }
}

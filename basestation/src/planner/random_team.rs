//! Random scenarios of any team size: the thesis's agent profiles (Table 4.4) repeated
//! over a larger team, with its task types (Table 4.5) or, for comparisons with
//! routing solvers that cannot model coalitions, task types that one agent can do.

use crate::planner::model::MAX_AGENTS;
use crate::planner::rng::SplitMix64;
use crate::planner::scenario::{AgentKind, AgentSpec, MissionState, Scenario, TaskSpec};

/// Most tasks a generated scenario may have.
pub const MAX_TASKS: usize = 100_000;

/// The thesis's four agent profiles (Table 4.4), repeated over the team.
const PROFILES: [(AgentKind, &[&str]); 4] = [
    (AgentKind::Astronaut, &["GRABBING", "ROCK_RECOGNITION"]),
    (
        AgentKind::Rover,
        &["TAKING_PICTURE", "STORAGE", "WATER_ANALYSIS"],
    ),
    (
        AgentKind::Rover,
        &["DRILLING", "STORAGE", "ROCK_RECOGNITION"],
    ),
    (
        AgentKind::Rover,
        &["DRILLING", "TAKING_PICTURE", "WATER_ANALYSIS"],
    ),
];

/// A task type: name, competences, duration (s) and energy per member.
type TaskType = (&'static str, &'static [&'static str], f64, f64);

/// The thesis's task types (Table 4.5); rock sampling and the water test need two
/// agents of the profiles above.
const THESIS_TYPES: [TaskType; 5] = [
    ("TAKE_PICTURE", &["TAKING_PICTURE"], 2.0, 2.0),
    ("TAKE_PICTURE_APPROVAL", &["TAKING_PICTURE"], 3.0, 2.0),
    (
        "ROCK_SAMPLING",
        &["ROCK_RECOGNITION", "GRABBING", "STORAGE"],
        6.0,
        5.0,
    ),
    (
        "WATER_TEST",
        &["ROCK_RECOGNITION", "WATER_ANALYSIS"],
        5.0,
        4.0,
    ),
    ("DRILL_ROCK", &["DRILLING"], 7.0, 8.0),
];

/// Task types that each need one competence, so one agent can do any of them.
const SOLO_TYPES: [TaskType; 4] = [
    ("TAKE_PICTURE", &["TAKING_PICTURE"], 2.0, 2.0),
    ("DRILL_ROCK", &["DRILLING"], 7.0, 8.0),
    ("WATER_SAMPLE", &["WATER_ANALYSIS"], 5.0, 4.0),
    ("ROCK_SCAN", &["ROCK_RECOGNITION"], 4.0, 3.0),
];

/// What [`generate`] makes.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamConfig {
    /// Scenario name.
    pub name: String,
    /// Seed of the map.
    pub seed: u64,
    /// Agents, 1 to [`MAX_AGENTS`].
    pub agents: usize,
    /// Tasks, up to [`MAX_TASKS`].
    pub tasks: usize,
    /// Only task types one agent can do alone: no coalitions.
    pub solo: bool,
    /// Energy of every agent at the start.
    pub energy: f64,
    /// Chance that a task must wait for a random earlier one (`after`), 0 to 1.
    pub precedence: f64,
}

/// A team configuration that cannot be generated.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TeamConfigError {
    /// Agents out of range.
    #[error("agents must be 1 to {MAX_AGENTS}")]
    Agents,
    /// Tasks out of range.
    #[error("tasks must be at most {MAX_TASKS}")]
    Tasks,
    /// Energy not a finite number at least 0.
    #[error("energy must be a finite number at least 0")]
    Energy,
    /// Precedence chance out of range.
    #[error("the precedence chance must be between 0 and 1")]
    Precedence,
}

impl TeamConfig {
    /// Checks every field against its range.
    pub fn check(&self) -> Result<(), TeamConfigError> {
        let rules = [
            (
                (1..=MAX_AGENTS).contains(&self.agents),
                TeamConfigError::Agents,
            ),
            (self.tasks <= MAX_TASKS, TeamConfigError::Tasks),
            (
                self.energy.is_finite() && self.energy >= 0.0,
                TeamConfigError::Energy,
            ),
            (
                (0.0..=1.0).contains(&self.precedence),
                TeamConfigError::Precedence,
            ),
        ];
        match rules.into_iter().find(|(ok, _)| !ok) {
            Some((_, e)) => Err(e),
            None => Ok(()),
        }
    }

    /// The side of the square map, m: the thesis's 100 m for four agents, growing
    /// with the team so that each agent has as much ground.
    pub fn side_m(&self) -> f64 {
        100.0 * (self.agents as f64 / 4.0).sqrt().max(1.0)
    }
}

/// Centimetre precision keeps generated files short and exact in TOML.
fn round(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// A random scenario for `cfg`.
pub fn generate(cfg: &TeamConfig) -> Result<Scenario, TeamConfigError> {
    cfg.check()?;
    let mut rng = SplitMix64::new(cfg.seed);
    let half = cfg.side_m() / 2.0;
    // The team starts in the middle quarter of the map, around the base.
    let agents = (0..cfg.agents)
        .map(|i| {
            let (kind, competences) = PROFILES[i % PROFILES.len()];
            let position = [
                round(rng.range_f64(-half / 2.0, half / 2.0)),
                round(rng.range_f64(-half / 2.0, half / 2.0)),
            ];
            AgentSpec {
                id: format!(
                    "{}{i}",
                    if kind == AgentKind::Astronaut {
                        "astronaut"
                    } else {
                        "rover"
                    }
                ),
                kind,
                position,
                speed: 3.0,
                energy: cfg.energy,
                energy_per_meter: 1.0,
                competences: competences.iter().map(|c| c.to_string()).collect(),
                life_support: true,
            }
        })
        .collect();
    let types: &[TaskType] = if cfg.solo { &SOLO_TYPES } else { &THESIS_TYPES };
    let mut tasks: Vec<TaskSpec> = Vec::with_capacity(cfg.tasks);
    for k in 0..cfg.tasks {
        let (kind, competences, duration, energy) = types[rng.below(types.len())];
        let position = [
            round(rng.range_f64(-half, half)),
            round(rng.range_f64(-half, half)),
        ];
        let mut after = Vec::new();
        if k > 0 && rng.next_f64() < cfg.precedence {
            after.push(format!("t{}", rng.below(k)));
        }
        tasks.push(TaskSpec {
            id: format!("t{k}"),
            kind: kind.to_string(),
            position,
            competences: competences.iter().map(|c| c.to_string()).collect(),
            duration,
            energy,
            after,
            approval: false,
            value: 1.0,
        });
    }
    Ok(Scenario {
        name: cfg.name.clone(),
        seed: Some(cfg.seed),
        agents,
        tasks,
        state: MissionState::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::model::Model;

    fn config(agents: usize, tasks: usize, solo: bool) -> TeamConfig {
        TeamConfig {
            name: "team".into(),
            seed: 3,
            agents,
            tasks,
            solo,
            energy: 500.0,
            precedence: 0.2,
        }
    }

    #[test]
    fn a_generated_team_is_valid_and_the_same_for_the_same_seed() {
        let s = generate(&config(128, 500, false)).unwrap();
        s.validate("generated").unwrap();
        assert_eq!(s.agents.len(), 128);
        assert_eq!(s, generate(&config(128, 500, false)).unwrap());
        assert!(s.tasks.iter().any(|t| !t.after.is_empty()));
    }

    #[test]
    fn solo_tasks_each_have_a_single_agent_coalition() {
        let s = generate(&config(4, 60, true)).unwrap();
        let model = Model::new(&s).unwrap();
        for t in &model.tasks {
            assert!(
                t.coalitions.iter().any(|c| c.count_ones() == 1),
                "{} needs a coalition",
                t.id
            );
        }
    }

    #[test]
    fn out_of_range_settings_are_refused_by_name() {
        let bad = [
            (
                TeamConfig {
                    agents: 0,
                    ..config(4, 1, true)
                },
                TeamConfigError::Agents,
            ),
            (
                TeamConfig {
                    agents: 129,
                    ..config(4, 1, true)
                },
                TeamConfigError::Agents,
            ),
            (
                TeamConfig {
                    tasks: MAX_TASKS + 1,
                    ..config(4, 1, true)
                },
                TeamConfigError::Tasks,
            ),
            (
                TeamConfig {
                    energy: f64::NAN,
                    ..config(4, 1, true)
                },
                TeamConfigError::Energy,
            ),
            (
                TeamConfig {
                    precedence: 1.5,
                    ..config(4, 1, true)
                },
                TeamConfigError::Precedence,
            ),
        ];
        for (cfg, want) in bad {
            assert_eq!(generate(&cfg).unwrap_err(), want);
        }
    }
}

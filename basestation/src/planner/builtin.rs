//! Built-in scenarios: the thesis's cases (chapter 4, chapter 7) and a generator of
//! more of the same kind.
//!
//! The thesis gives the agents' competences (Table 4.4), the task types (Table 4.5),
//! the speeds (3 m/s) and the task durations (2 to 7 s, section 4.2) but not the maps,
//! which it drew at random; the maps here come from the in-crate generator with fixed
//! seeds, so every build prints the same files.

use super::rng::SplitMix64;
use super::scenario::{AgentKind, AgentSpec, MissionState, Scenario, TaskSpec};

/// Names of the built-in scenarios, as `basestation scenario list` prints them.
pub const NAMES: [&str; 6] = [
    "thesis-base",
    "thesis-two-rovers",
    "thesis-24",
    "thesis-100",
    "field-7",
    "lab-demo",
];

/// One line per built-in scenario, for `scenario list`.
pub fn describe(name: &str) -> Option<&'static str> {
    Some(match name {
        "thesis-base" => {
            "thesis 4.2.1.1: 1 astronaut + 3 rovers (Table 4.4), 6 tasks of Table 4.5 over 10 locations"
        }
        "thesis-two-rovers" => {
            "thesis 4.2.1.2: 2 rovers, 3 drilling tasks; branching 1 gives the poor plan, 2 the good one"
        }
        "thesis-24" => "thesis 4.2.3: 24 tasks, energy-limited so not every task can be done",
        "thesis-100" => "thesis 4.2.2: 100 tasks, energy-limited",
        "field-7" => {
            "thesis 7.3: lab rover, astronaut and 2 simulated rovers, 7 tasks, one collaborative rock sample"
        }
        "lab-demo" => {
            "the demo with a real rover: astronaut, lab rover (real stack), simulated rover, 4 tasks a few metres apart"
        }
        _ => return None,
    })
}

/// The built-in scenario `name`, if there is one.
pub fn scenario(name: &str) -> Option<Scenario> {
    Some(match name {
        "thesis-base" => generate(&GeneratorConfig {
            name: "thesis-base".into(),
            seed: 4_2_1_1,
            task_types: Some(vec![
                TaskType::DrillRock,
                TaskType::TakePictureApproval,
                TaskType::TakePictureApproval,
                TaskType::WaterTest,
                TaskType::TakePicture,
                TaskType::RockSampling,
            ]),
            tasks: 6,
            side_m: 60.0,
            energy: 1000.0,
            precedence_probability: 0.0,
        }),
        "thesis-two-rovers" => two_rovers(),
        "thesis-24" => generate(&GeneratorConfig::thesis_kind("thesis-24", 24, 4_2_3)),
        "thesis-100" => generate(&GeneratorConfig::thesis_kind("thesis-100", 100, 4_2_2)),
        "field-7" => field_7(),
        "lab-demo" => lab_demo(),
        _ => return None,
    })
}

/// The task types of the thesis's Table 4.5.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskType {
    /// TAKE_PICTURE {TAKING_PICTURE}.
    TakePicture,
    /// TAKE_PICTURE_APPROVAL {TAKING_PICTURE}, needs the astronaut's yes/no.
    TakePictureApproval,
    /// ROCK_SAMPLING {ROCK_RECOGNITION, GRABBING, STORAGE}.
    RockSampling,
    /// WATER_TEST {ROCK_RECOGNITION, WATER_ANALYSIS}.
    WaterTest,
    /// DRILL_ROCK {DRILLING}.
    DrillRock,
}

impl TaskType {
    const ALL: [TaskType; 5] = [
        TaskType::TakePicture,
        TaskType::TakePictureApproval,
        TaskType::RockSampling,
        TaskType::WaterTest,
        TaskType::DrillRock,
    ];

    /// (type name, competences, duration s, energy, approval). Durations span the
    /// thesis's 2 to 7 s; energies are per member and in proportion to the effort.
    fn spec(self) -> (&'static str, &'static [&'static str], f64, f64, bool) {
        match self {
            TaskType::TakePicture => ("TAKE_PICTURE", &["TAKING_PICTURE"], 2.0, 2.0, false),
            TaskType::TakePictureApproval => {
                ("TAKE_PICTURE_APPROVAL", &["TAKING_PICTURE"], 3.0, 2.0, true)
            }
            TaskType::RockSampling => (
                "ROCK_SAMPLING",
                &["ROCK_RECOGNITION", "GRABBING", "STORAGE"],
                6.0,
                5.0,
                false,
            ),
            TaskType::WaterTest => (
                "WATER_TEST",
                &["ROCK_RECOGNITION", "WATER_ANALYSIS"],
                5.0,
                4.0,
                false,
            ),
            TaskType::DrillRock => ("DRILL_ROCK", &["DRILLING"], 7.0, 8.0, false),
        }
    }
}

/// What [`generate`] makes.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorConfig {
    /// Scenario name.
    pub name: String,
    /// Seed of the map.
    pub seed: u64,
    /// Number of tasks.
    pub tasks: usize,
    /// Task types in order, or `None` for uniformly random types.
    pub task_types: Option<Vec<TaskType>>,
    /// The map is a square of this side centred on the base, m.
    pub side_m: f64,
    /// Energy of every agent at the start.
    pub energy: f64,
    /// Chance that a water test must wait for an earlier rock sample.
    pub precedence_probability: f64,
}

impl GeneratorConfig {
    /// The thesis's kind of random case: its four agents and five task types on a
    /// 100 m map, with an energy budget that lets the team do about four tasks in five
    /// of a 24-task case (thesis 4.2.3: 16 to 20 of 24) and far fewer of a larger one.
    pub fn thesis_kind(name: &str, tasks: usize, seed: u64) -> Self {
        GeneratorConfig {
            name: name.to_string(),
            seed,
            tasks,
            task_types: None,
            side_m: 100.0,
            energy: 200.0,
            precedence_probability: 0.15,
        }
    }
}

fn agent(
    id: &str,
    kind: AgentKind,
    position: [f64; 2],
    speed: f64,
    energy: f64,
    comps: &[&str],
) -> AgentSpec {
    AgentSpec {
        id: id.to_string(),
        kind,
        position,
        speed,
        energy,
        energy_per_meter: 1.0,
        competences: comps.iter().map(|c| c.to_string()).collect(),
        // Thesis 4.2.4: all mobile agents carry life support.
        life_support: true,
    }
}

fn task(id: String, ty: TaskType, position: [f64; 2]) -> TaskSpec {
    let (kind, comps, duration, energy, approval) = ty.spec();
    TaskSpec {
        id,
        kind: kind.to_string(),
        position,
        competences: comps.iter().map(|c| c.to_string()).collect(),
        duration,
        energy,
        after: Vec::new(),
        approval,
        value: 1.0,
    }
}

/// The thesis's team (Table 4.4) around the base at the origin.
fn thesis_team(rng: &mut SplitMix64, energy: f64) -> Vec<AgentSpec> {
    let mut near_base = || {
        [
            round(rng.range_f64(-10.0, 10.0)),
            round(rng.range_f64(-10.0, 10.0)),
        ]
    };
    vec![
        agent(
            "astronaut0",
            AgentKind::Astronaut,
            near_base(),
            3.0,
            energy,
            &["GRABBING", "ROCK_RECOGNITION"],
        ),
        agent(
            "rover1",
            AgentKind::Rover,
            near_base(),
            3.0,
            energy,
            &["TAKING_PICTURE", "STORAGE", "WATER_ANALYSIS"],
        ),
        agent(
            "rover2",
            AgentKind::Rover,
            near_base(),
            3.0,
            energy,
            &["DRILLING", "STORAGE", "ROCK_RECOGNITION"],
        ),
        agent(
            "rover3",
            AgentKind::Rover,
            near_base(),
            3.0,
            energy,
            &["DRILLING", "TAKING_PICTURE", "WATER_ANALYSIS"],
        ),
    ]
}

/// Centimetre precision keeps generated files short and exact in TOML.
fn round(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// A random scenario of the thesis's kind.
pub fn generate(cfg: &GeneratorConfig) -> Scenario {
    let mut rng = SplitMix64::new(cfg.seed);
    let agents = thesis_team(&mut rng, cfg.energy);
    let half = cfg.side_m / 2.0;
    let mut tasks: Vec<TaskSpec> = Vec::with_capacity(cfg.tasks);
    for i in 0..cfg.tasks {
        let ty = match &cfg.task_types {
            Some(types) => types[i % types.len().max(1)],
            None => TaskType::ALL[rng.below(TaskType::ALL.len())],
        };
        let pos = [
            round(rng.range_f64(-half, half)),
            round(rng.range_f64(-half, half)),
        ];
        let mut t = task(format!("t{i}"), ty, pos);
        if ty == TaskType::WaterTest && rng.next_f64() < cfg.precedence_probability {
            // Thesis 3.3.2: "a rock sample ... must be completed before a water test".
            let samples: Vec<&TaskSpec> =
                tasks.iter().filter(|t| t.kind == "ROCK_SAMPLING").collect();
            if !samples.is_empty() {
                t.after.push(samples[rng.below(samples.len())].id.clone());
            }
        }
        tasks.push(t);
    }
    Scenario {
        name: cfg.name.clone(),
        seed: Some(cfg.seed),
        agents,
        tasks,
        state: MissionState::default(),
    }
}

/// Thesis 4.2.1.2 (Figure 4.7): two drilling rovers, two tasks close together between
/// them and one farther away. Sent greedily, each rover takes a near task and one of
/// them must then travel to the far one; the good plan gives both near tasks to one
/// rover and sends the other straight to the far task.
fn two_rovers() -> Scenario {
    let drill = &["DRILLING"];
    Scenario {
        name: "thesis-two-rovers".into(),
        seed: None,
        agents: vec![
            agent("rover1", AgentKind::Rover, [0.0, 0.0], 3.0, 500.0, drill),
            agent("rover2", AgentKind::Rover, [0.0, 6.0], 3.0, 500.0, drill),
        ],
        tasks: vec![
            task("drill_a".into(), TaskType::DrillRock, [4.0, 2.0]),
            task("drill_b".into(), TaskType::DrillRock, [4.0, 4.0]),
            task("drill_c".into(), TaskType::DrillRock, [-12.0, 22.0]),
        ],
        state: MissionState::default(),
    }
}

/// Thesis 7.3 (Figure 7.8): the lab rover (pictures, storage) and the astronaut
/// (recognition, grabbing) must sample a rock together; two simulated rovers help.
/// Speeds and durations are the field values, not the sped-up simulation's.
fn field_7() -> Scenario {
    let mut agents = vec![
        agent(
            "astronaut0",
            AgentKind::Astronaut,
            [0.0, 0.0],
            1.0,
            300.0,
            &["ROCK_RECOGNITION", "GRABBING"],
        ),
        agent(
            "lab_rover",
            AgentKind::Rover,
            [1.0, 0.0],
            0.2,
            120.0,
            &["TAKING_PICTURE", "STORAGE"],
        ),
        agent(
            "sim_rover1",
            AgentKind::Rover,
            [0.0, 2.0],
            0.3,
            150.0,
            &["DRILLING", "TAKING_PICTURE"],
        ),
        agent(
            "sim_rover2",
            AgentKind::Rover,
            [2.0, 2.0],
            0.3,
            150.0,
            &["DRILLING", "WATER_ANALYSIS", "ROCK_RECOGNITION"],
        ),
    ];
    agents[1].life_support = false;
    let t = |id: &str, ty: TaskType, pos: [f64; 2], duration: f64| {
        let mut t = task(id.into(), ty, pos);
        t.duration = duration;
        t
    };
    let mut sample = t("rock_sample", TaskType::RockSampling, [3.5, 1.0], 90.0);
    sample.value = 3.0;
    Scenario {
        name: "field-7".into(),
        seed: None,
        agents,
        tasks: vec![
            t("picture1", TaskType::TakePicture, [2.0, -1.5], 10.0),
            t("picture2", TaskType::TakePicture, [-1.5, 3.0], 10.0),
            t("picture3", TaskType::TakePictureApproval, [4.0, 3.0], 15.0),
            t("drill1", TaskType::DrillRock, [-2.0, 5.0], 60.0),
            t("drill2", TaskType::DrillRock, [5.0, 5.5], 60.0),
            t("water_test", TaskType::WaterTest, [3.0, 6.0], 45.0),
            sample,
        ],
        state: MissionState::default(),
    }
}

/// The demo with a real rover (`basestation demo`): thesis 7.3's kind of team on a
/// lab floor. The lab rover, which runs on the real stack against hal-sim at 1x,
/// takes two pictures about 1.5 m apart (one needs the astronaut's approval); the
/// simulated rover drills and tests water. The lab rover has no life support, so an
/// emergency sends the simulated rover. hal-sim's built-in world has objects at
/// (1.5, 0.3), (2.2, -0.4) and (3, 0) of its own frame, which starts at the lab
/// rover's position: the picture spots keep clear of them.
fn lab_demo() -> Scenario {
    let mut agents = vec![
        agent(
            "astronaut0",
            AgentKind::Astronaut,
            [0.0, 0.0],
            1.0,
            300.0,
            &["ROCK_RECOGNITION", "GRABBING"],
        ),
        agent(
            "lab_rover",
            AgentKind::Rover,
            [1.0, 0.0],
            0.12,
            120.0,
            &["TAKING_PICTURE"],
        ),
        agent(
            "sim_rover1",
            AgentKind::Rover,
            [0.0, 2.0],
            0.3,
            150.0,
            &["DRILLING", "WATER_ANALYSIS", "ROCK_RECOGNITION"],
        ),
    ];
    agents[1].life_support = false;
    let t = |id: &str, ty: TaskType, pos: [f64; 2], duration: f64| {
        let mut t = task(id.into(), ty, pos);
        t.duration = duration;
        t
    };
    Scenario {
        name: "lab-demo".into(),
        seed: None,
        agents,
        tasks: vec![
            t("picture1", TaskType::TakePicture, [2.2, -1.0], 5.0),
            t("picture2", TaskType::TakePictureApproval, [1.2, -2.0], 5.0),
            t("drill1", TaskType::DrillRock, [-1.0, 3.0], 15.0),
            t("water_test", TaskType::WaterTest, [1.0, 3.5], 10.0),
        ],
        state: MissionState::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_is_valid_and_round_trips_through_toml() {
        for name in NAMES {
            let s = scenario(name).unwrap();
            assert!(s.violations().is_empty(), "{name}: {:?}", s.violations());
            assert!(describe(name).is_some());
            let back = Scenario::from_toml_str(&s.to_toml_string(), name).unwrap();
            assert_eq!(back, s, "{name}");
        }
    }

    #[test]
    fn the_field_rock_sample_needs_the_astronaut_and_the_lab_rover_together() {
        let model = crate::planner::model::Model::new(&scenario("field-7").unwrap()).unwrap();
        let t = model.task_index("rock_sample").unwrap();
        assert_eq!(model.tasks[t].coalitions, vec![0b11]);
    }

    #[test]
    fn the_generator_makes_the_same_scenario_for_the_same_seed() {
        let a = generate(&GeneratorConfig::thesis_kind("x", 30, 5));
        let b = generate(&GeneratorConfig::thesis_kind("x", 30, 5));
        let c = generate(&GeneratorConfig::thesis_kind("x", 30, 6));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.tasks.len(), 30);
    }
}

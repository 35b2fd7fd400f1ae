//! Scenario files: the agents, the tasks and the mission state a plan starts from.
//!
//! The format is fixed by the team planning spec (`spec/planning.md`, "Scenario file"):
//! TOML or JSON with the same structure. Loading never plans from a bad file: every
//! rule is checked first and each broken rule is reported with the file, the entry and
//! the rule.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use serde::{Deserialize, Serialize};

/// What an agent is; astronauts can be in need of help, rovers cannot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// A robotic agent.
    Rover,
    /// A human agent.
    Astronaut,
}

/// One mobile agent as the scenario file describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// Unique id, `[A-Za-z0-9_-]+`.
    pub id: String,
    /// Rover or astronaut.
    pub kind: AgentKind,
    /// Current position `(x, y)` in metres, each within [`POSITION_M`].
    #[serde(deserialize_with = "exact_point")]
    pub position: [f64; 2],
    /// Expected traverse speed in m/s, within [`SPEED_MPS`].
    pub speed: f64,
    /// Energy available now, within [`ENERGY`].
    pub energy: f64,
    /// Traverse cost per metre, within [`ENERGY_PER_METER`].
    pub energy_per_meter: f64,
    /// Competence names the agent brings to a coalition.
    #[serde(default)]
    pub competences: Vec<String>,
    /// Whether it carries life support and can rescue an astronaut.
    #[serde(default)]
    pub life_support: bool,
}

/// One task as the scenario file describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Unique id, `[A-Za-z0-9_-]+`.
    pub id: String,
    /// Free-form upper-case task type, for example `ROCK_SAMPLING`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Where it is done `(x, y)` in metres, each within [`POSITION_M`].
    #[serde(deserialize_with = "exact_point")]
    pub position: [f64; 2],
    /// Competences the coalition must cover together; empty means any agent.
    #[serde(default)]
    pub competences: Vec<String>,
    /// Expected execution time in seconds, within [`DURATION_S`].
    pub duration: f64,
    /// Energy charged to each member of the coalition, within [`ENERGY`].
    pub energy: f64,
    /// Ids of tasks that must end before this one starts.
    #[serde(default)]
    pub after: Vec<String>,
    /// The result needs an astronaut's yes/no (used by the executive only).
    #[serde(default)]
    pub approval: bool,
    /// Science value, within [`VALUE`]; the planner maximises the total.
    #[serde(default = "default_value")]
    pub value: f64,
}

fn default_value() -> f64 {
    1.0
}

/// The range a scenario number must lie in: what a field team could mean, so that
/// no sum, product or quotient the planner forms can overflow (`basestation/PLANNER.md`,
/// "Scenario bounds").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// Lowest value allowed.
    pub min: f64,
    /// Whether `min` itself is allowed (`false`: the value must be above it).
    pub min_allowed: bool,
    /// Highest value allowed.
    pub max: f64,
    /// The unit, as the error names it (`""` for none).
    pub unit: &'static str,
}

impl Bound {
    /// Whether `v` is a number in the range.
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && v <= self.max
            && if self.min_allowed {
                v >= self.min
            } else {
                v > self.min
            }
    }

    /// The range as the error states it, e.g. `from 0.001 to 50 m/s`.
    fn describe(&self) -> String {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        if self.min_allowed {
            format!("from {} to {}{unit}", self.min, self.max)
        } else {
            format!("above {} and at most {}{unit}", self.min, self.max)
        }
    }
}

/// Each coordinate of a position: within 100 km of the mission origin.
pub const POSITION_M: Bound = Bound {
    min: -100_000.0,
    min_allowed: true,
    max: 100_000.0,
    unit: "m",
};
/// An agent's speed: a crawling rover to a fast vehicle.
pub const SPEED_MPS: Bound = Bound {
    min: 0.001,
    min_allowed: true,
    max: 50.0,
    unit: "m/s",
};
/// A task's duration: up to a week.
pub const DURATION_S: Bound = Bound {
    min: 0.0,
    min_allowed: true,
    max: 604_800.0,
    unit: "s",
};
/// An agent's energy, and the energy a task charges each member.
pub const ENERGY: Bound = Bound {
    min: 0.0,
    min_allowed: true,
    max: 1e9,
    unit: "",
};
/// A traverse's energy per metre.
pub const ENERGY_PER_METER: Bound = Bound {
    min: 0.0,
    min_allowed: true,
    max: 1e6,
    unit: "per m",
};
/// A task's science value.
pub const VALUE: Bound = Bound {
    min: 0.0,
    min_allowed: false,
    max: 1e6,
    unit: "",
};

/// A position as exactly two numbers: TOML would otherwise drop a third one silently.
fn exact_point<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let values = Vec::<f64>::deserialize(d)?;
    match values[..] {
        [x, y] => Ok([x, y]),
        _ => Err(serde::de::Error::invalid_length(
            values.len(),
            &"a position of exactly two numbers [x, y]",
        )),
    }
}

/// An open request for help from an astronaut.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HelpRequest {
    /// Id of the astronaut asking.
    pub astronaut: String,
    /// `"emergency"` (exactly, in lower case) or the name of the competence needed,
    /// e.g. `WATER_SENSOR`. Other spellings of "emergency" are rejected.
    pub kind: String,
}

impl HelpRequest {
    /// The `kind` that asks for a life-support rescue.
    pub const EMERGENCY: &'static str = "emergency";

    /// Whether this request is an emergency (a rescue) rather than a competence.
    pub fn is_emergency(&self) -> bool {
        self.kind == Self::EMERGENCY
    }
}

/// The state of a running mission a re-plan starts from (all parts optional).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionState {
    /// Tasks already completed: not planned again, they satisfy `after`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub done: Vec<String>,
    /// Agents that cannot act.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disabled: Vec<String>,
    /// Open requests for help.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub help: Vec<HelpRequest>,
}

impl MissionState {
    /// True when the block says nothing (a fresh mission).
    pub fn is_empty(&self) -> bool {
        self.done.is_empty() && self.disabled.is_empty() && self.help.is_empty()
    }

    /// Whether an emergency is open, which puts the planner in emergency mode.
    pub fn has_emergency(&self) -> bool {
        self.help.iter().any(HelpRequest::is_emergency)
    }
}

/// A whole scenario: the team, the work and the mission state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free text name, copied into the plan output.
    pub name: String,
    /// The seed that generated it, when it was generated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The agents (`[[agent]]` tables).
    #[serde(rename = "agent", default)]
    pub agents: Vec<AgentSpec>,
    /// The tasks (`[[task]]` tables).
    #[serde(rename = "task", default)]
    pub tasks: Vec<TaskSpec>,
    /// Optional re-planning state (`[state]`).
    #[serde(default, skip_serializing_if = "MissionState::is_empty")]
    pub state: MissionState,
}

/// One broken rule: which entry and what rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuleViolation {
    /// The entry, e.g. `task "t3"` or `state.help[0]`.
    pub entry: String,
    /// The rule it breaks, phrased so the fix is obvious.
    pub rule: String,
}

/// Why a scenario could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is neither `.toml` nor `.json`.
    #[error("{path}: unknown scenario format - name the file *.toml or *.json")]
    UnknownFormat {
        /// The file.
        path: String,
    },
    /// The text does not parse into the scenario structure.
    // The parser's error is shown in the message, not chained as a source, so a
    // report prints it (several lines for TOML) once.
    #[error("{path}: not a valid scenario: {error}")]
    Parse {
        /// The file.
        path: String,
        /// What the parser said, including the line where it applies.
        error: ParseError,
    },
    /// The structure parsed but breaks the model's rules.
    #[error("{path}: {} - fix these entries and load again", format_violations(.violations))]
    Invalid {
        /// The file.
        path: String,
        /// Every broken rule found.
        violations: Vec<RuleViolation>,
    },
}

/// A scenario file's text that does not parse, by format.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    /// TOML syntax, or a TOML value that does not fit the structure (boxed: the
    /// error is large, and every scenario result carries its size).
    #[error("{}", .0.to_string().trim_end())]
    Toml(Box<toml::de::Error>),
    /// JSON syntax, or a JSON value that does not fit the structure.
    #[error("{0}")]
    Json(serde_json::Error),
}

fn format_violations(violations: &[RuleViolation]) -> String {
    violations
        .iter()
        .map(|v| format!("{}: {}", v.entry, v.rule))
        .collect::<Vec<_>>()
        .join("; ")
}

impl Scenario {
    /// Loads and validates a `.toml` or `.json` scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: shown.clone(),
            source,
        })?;
        match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => Self::from_toml_str(&text, &shown),
            Some("json") => Self::from_json_str(&text, &shown),
            _ => Err(ScenarioError::UnknownFormat { path: shown }),
        }
    }

    /// Parses and validates TOML text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: origin.to_string(),
            error: ParseError::Toml(Box::new(e)),
        })?;
        scenario.validate(origin)?;
        Ok(scenario)
    }

    /// Parses and validates JSON text; `origin` names the source in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = serde_json::from_str(text).map_err(|e| ScenarioError::Parse {
            path: origin.to_string(),
            error: ParseError::Json(e),
        })?;
        scenario.validate(origin)?;
        Ok(scenario)
    }

    /// The scenario as a TOML scenario file.
    pub fn to_toml_string(&self) -> String {
        // The structure only holds strings, numbers, arrays and tables, which TOML
        // always represents, so a failure here is a broken invariant.
        toml::to_string(self)
            .unwrap_or_else(|e| panic!("scenario is always TOML-representable: {e}"))
    }

    /// Checks every rule of the spec; `origin` names the source in the error.
    pub fn validate(&self, origin: &str) -> Result<(), ScenarioError> {
        let violations = self.violations();
        if violations.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid {
                path: origin.to_string(),
                violations,
            })
        }
    }

    /// Every broken rule, in file order (empty for a valid scenario).
    pub fn violations(&self) -> Vec<RuleViolation> {
        let mut out = Vec::new();
        let mut bad = |entry: String, rule: &str| {
            out.push(RuleViolation {
                entry,
                rule: rule.to_string(),
            })
        };
        if self.agents.is_empty() {
            bad(
                "scenario".into(),
                "has no [[agent]]: add at least one agent",
            );
        }
        if self.agents.len() > super::model::MAX_AGENTS {
            bad(
                "scenario".into(),
                "has more than 128 agents, the planner's limit",
            );
        }
        let mut agent_ids = HashSet::new();
        for agent in &self.agents {
            let entry = format!("agent \"{}\"", agent.id);
            check_id(&agent.id, &entry, &mut bad);
            if !agent_ids.insert(agent.id.as_str()) {
                bad(
                    entry.clone(),
                    "id is used by another agent: ids must be unique",
                );
            }
            check_point(agent.position, &entry, &mut bad);
            for (key, v, bound) in [
                ("speed", agent.speed, SPEED_MPS),
                ("energy", agent.energy, ENERGY),
                ("energy_per_meter", agent.energy_per_meter, ENERGY_PER_METER),
            ] {
                check_number(key, v, bound, &entry, &mut bad);
            }
            for c in &agent.competences {
                check_competence(c, &entry, &mut bad);
            }
        }
        let task_index: HashMap<&str, usize> = self
            .tasks
            .iter()
            .enumerate()
            .map(|(i, t)| (t.id.as_str(), i))
            .collect();
        let mut task_ids = HashSet::new();
        for task in &self.tasks {
            let entry = format!("task \"{}\"", task.id);
            check_id(&task.id, &entry, &mut bad);
            if !task_ids.insert(task.id.as_str()) {
                bad(
                    entry.clone(),
                    "id is used by another task: ids must be unique",
                );
            }
            check_point(task.position, &entry, &mut bad);
            for (key, v, bound) in [
                ("duration", task.duration, DURATION_S),
                ("energy", task.energy, ENERGY),
                ("value", task.value, VALUE),
            ] {
                check_number(key, v, bound, &entry, &mut bad);
            }
            for c in &task.competences {
                check_competence(c, &entry, &mut bad);
            }
            for dep in &task.after {
                if dep == &task.id {
                    bad(entry.clone(), "lists itself in `after`");
                } else if !task_index.contains_key(dep.as_str()) {
                    bad(
                        entry.clone(),
                        &format!("`after` names unknown task \"{dep}\""),
                    );
                }
            }
        }
        if let Some(cycle) = self.find_cycle(&task_index) {
            bad(
                format!("task \"{}\"", cycle[0]),
                &format!(
                    "`after` forms a cycle: {} - no order can satisfy it",
                    cycle.join(" -> ")
                ),
            );
        }
        self.state_violations(&agent_ids, &task_index, &mut bad);
        out
    }

    fn state_violations(
        &self,
        agent_ids: &HashSet<&str>,
        task_index: &HashMap<&str, usize>,
        bad: &mut impl FnMut(String, &str),
    ) {
        for id in &self.state.done {
            if !task_index.contains_key(id.as_str()) {
                bad("state.done".into(), &format!("names unknown task \"{id}\""));
            }
        }
        for id in &self.state.disabled {
            if !agent_ids.contains(id.as_str()) {
                bad(
                    "state.disabled".into(),
                    &format!("names unknown agent \"{id}\""),
                );
            }
        }
        let mut in_need = HashSet::new();
        for (i, help) in self.state.help.iter().enumerate() {
            let entry = format!("state.help[{i}]");
            match self.agents.iter().find(|a| a.id == help.astronaut) {
                None => bad(
                    entry.clone(),
                    &format!("names unknown agent \"{}\"", help.astronaut),
                ),
                Some(a) if a.kind != AgentKind::Astronaut => {
                    bad(entry.clone(), "only an astronaut can ask for help")
                }
                Some(_) => {}
            }
            if !in_need.insert(help.astronaut.as_str()) {
                bad(
                    entry.clone(),
                    "this astronaut already has an open request: keep one",
                );
            }
            if help.is_emergency() {
            } else if help.kind.eq_ignore_ascii_case(HelpRequest::EMERGENCY) {
                // Read as a competence, it would silently plan no rescue at all.
                bad(
                    entry.clone(),
                    &format!(
                        "kind \"{}\" is not a help kind: write \"emergency\" in lower case for a rescue",
                        help.kind
                    ),
                );
            } else {
                check_competence(&help.kind, &entry, bad);
            }
        }
    }

    /// A cycle in `after` as a list of ids (first repeated at the end), if any.
    fn find_cycle(&self, index: &HashMap<&str, usize>) -> Option<Vec<String>> {
        // Iterative three-colour depth-first search over the `after` edges.
        let n = self.tasks.len();
        let mut colour = vec![0u8; n];
        for root in 0..n {
            if colour[root] != 0 {
                continue;
            }
            let mut stack = vec![(root, 0usize)];
            colour[root] = 1;
            while let Some(&mut (node, ref mut next)) = stack.last_mut() {
                let deps = &self.tasks[node].after;
                if *next < deps.len() {
                    let dep = deps[*next].as_str();
                    *next += 1;
                    let Some(&d) = index.get(dep) else { continue };
                    if colour[d] == 1 {
                        let start = stack.iter().position(|&(s, _)| s == d).unwrap_or(0);
                        let mut ids: Vec<String> = stack[start..]
                            .iter()
                            .map(|&(s, _)| self.tasks[s].id.clone())
                            .collect();
                        ids.push(self.tasks[d].id.clone());
                        return Some(ids);
                    }
                    if colour[d] == 0 {
                        colour[d] = 1;
                        stack.push((d, 0));
                    }
                } else {
                    colour[node] = 2;
                    stack.pop();
                }
            }
        }
        None
    }
}

fn check_id(id: &str, entry: &str, bad: &mut impl FnMut(String, &str)) {
    let ok = !id.is_empty()
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !ok {
        bad(
            entry.to_string(),
            "id must be non-empty and use only A-Z a-z 0-9 _ -",
        );
    }
}

fn check_point(p: [f64; 2], entry: &str, bad: &mut impl FnMut(String, &str)) {
    if !(POSITION_M.contains(p[0]) && POSITION_M.contains(p[1])) {
        bad(
            entry.to_string(),
            &format!(
                "position must be two numbers [x, y], each {}",
                POSITION_M.describe()
            ),
        );
    }
}

fn check_number(key: &str, v: f64, bound: Bound, entry: &str, bad: &mut impl FnMut(String, &str)) {
    if !bound.contains(v) {
        bad(
            entry.to_string(),
            &format!(
                "{key} must be a number {}, not {}",
                bound.describe(),
                shown(v)
            ),
        );
    }
}

/// A number as an error quotes it: in exponent form when plain digits would run long.
fn shown(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-3..1e9).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Whether `name` is a competence name: non-empty, `A-Z 0-9 _` only.
pub fn is_competence_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
}

fn check_competence(name: &str, entry: &str, bad: &mut impl FnMut(String, &str)) {
    if !is_competence_name(name) {
        bad(
            entry.to_string(),
            &format!("competence \"{name}\" must be an upper-case name (A-Z 0-9 _)"),
        );
    }
}

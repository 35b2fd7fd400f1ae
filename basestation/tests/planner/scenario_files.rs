//! Loading scenario files: both formats, and errors that name the file, entry and rule.

use std::path::PathBuf;

use basestation::planner::builtin;
use basestation::planner::scenario::{ParseError, Scenario, ScenarioError};

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("basestation-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

const GOOD: &str = r#"
name = "hand-written"

[[agent]]
id = "astronaut0"
kind = "astronaut"
position = [0.0, 0.0]
speed = 3.0
energy = 400.0
energy_per_meter = 1.0
competences = ["GRABBING", "ROCK_RECOGNITION"]
life_support = true

[[task]]
id = "t0"
type = "ROCK_SAMPLING"
position = [12.5, -3.0]
competences = ["GRABBING"]
duration = 5.0
energy = 10.0

[[task]]
id = "t1"
type = "TAKE_PICTURE"
position = [1.0, 1.0]
duration = 2.0
energy = 1.0
after = ["t0"]
value = 2.5

[state]
done = ["t0"]
"#;

#[test]
fn a_toml_file_and_its_json_twin_load_to_the_same_scenario() {
    let toml_path = temp_file("good.toml", GOOD);
    let from_toml = Scenario::load(&toml_path).unwrap();
    assert_eq!(from_toml.tasks[1].value, 2.5);
    assert_eq!(from_toml.tasks[0].value, 1.0, "value defaults to 1.0");
    assert_eq!(from_toml.state.done, vec!["t0".to_string()]);
    let json_path = temp_file("good.json", &serde_json::to_string(&from_toml).unwrap());
    assert_eq!(Scenario::load(&json_path).unwrap(), from_toml);
}

#[test]
fn every_broken_rule_is_reported_with_the_file_and_the_entry() {
    let bad = GOOD
        .replace("speed = 3.0", "speed = -1.0")
        .replace("after = [\"t0\"]", "after = [\"t9\"]")
        .replace(
            "done = [\"t0\"]",
            "done = [\"t0\"]\ndisabled = [\"rover7\"]",
        );
    let path = temp_file("bad.toml", &bad);
    let err = Scenario::load(&path).unwrap_err();
    let text = err.to_string();
    assert!(text.starts_with(&path.display().to_string()), "{text}");
    let ScenarioError::Invalid { violations, .. } = err else {
        panic!("{text}")
    };
    let found: Vec<(String, String)> = violations.into_iter().map(|v| (v.entry, v.rule)).collect();
    assert_eq!(found.len(), 3, "{found:?}");
    assert_eq!(found[0].0, "agent \"astronaut0\"");
    assert!(
        found[0]
            .1
            .contains("speed must be a number from 0.001 to 50 m/s, not -1"),
        "{}",
        found[0].1
    );
    assert_eq!(found[1].0, "task \"t1\"");
    assert!(found[1].1.contains("unknown task \"t9\""));
    assert!(found[2].1.contains("unknown agent \"rover7\""));
}

#[test]
fn cycles_duplicates_and_unknown_kinds_are_rejected() {
    let mut s = builtin::scenario("thesis-base").unwrap();
    for (from, to) in [(0, 1), (1, 2), (2, 0)] {
        let id = s.tasks[to].id.clone();
        s.tasks[from].after.push(id);
    }
    let twin = s.agents[1].id.clone();
    s.agents[2].id = twin;
    let rules: Vec<String> = s.violations().into_iter().map(|v| v.rule).collect();
    assert!(
        rules
            .iter()
            .any(|r| r.contains("cycle: t0 -> t1 -> t2 -> t0")),
        "{rules:?}"
    );
    assert!(
        rules.iter().any(|r| r.contains("ids must be unique")),
        "{rules:?}"
    );
    let text = GOOD.replace("kind = \"astronaut\"", "kind = \"robot\"");
    let err = Scenario::from_toml_str(&text, "kinds.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("kinds.toml: not a valid scenario") && err.contains("robot"),
        "{err}"
    );
}

#[test]
fn text_that_does_not_parse_names_the_format_and_the_place() {
    let err = Scenario::from_toml_str("name = ", "bad.toml").unwrap_err();
    assert!(
        matches!(
            &err,
            ScenarioError::Parse {
                error: ParseError::Toml(_),
                ..
            }
        ),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.starts_with("bad.toml: not a valid scenario: ")
            && text.contains("line 1")
            && !text.ends_with('\n'),
        "{text}"
    );
    let err = Scenario::from_json_str("{\"name\": 3}", "bad.json").unwrap_err();
    assert!(
        matches!(
            &err,
            ScenarioError::Parse {
                error: ParseError::Json(_),
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .starts_with("bad.json: not a valid scenario: invalid type"),
        "{err}"
    );
}

#[test]
fn a_missing_file_or_an_unknown_extension_says_what_to_do() {
    let missing = Scenario::load(std::path::Path::new("no/such/file.toml")).unwrap_err();
    assert!(
        missing
            .to_string()
            .contains("cannot read scenario file no/such/file.toml")
    );
    let path = temp_file("scenario.yaml", GOOD);
    let err = Scenario::load(&path).unwrap_err().to_string();
    assert!(err.contains("name the file *.toml or *.json"), "{err}");
}

#[test]
fn an_emergency_spelt_in_another_case_is_rejected_rather_than_read_as_a_competence() {
    for kind in ["EMERGENCY", "Emergency"] {
        let text =
            format!("{GOOD}\n[[state.help]]\nastronaut = \"astronaut0\"\nkind = \"{kind}\"\n");
        let err = Scenario::from_toml_str(&text, "help.toml").unwrap_err();
        let ScenarioError::Invalid { violations, .. } = &err else {
            panic!("{err}")
        };
        assert_eq!(violations.len(), 1, "{violations:?}");
        assert_eq!(violations[0].entry, "state.help[0]");
        assert!(
            violations[0].rule.contains(&format!("kind \"{kind}\""))
                && violations[0].rule.contains("\"emergency\" in lower case"),
            "{}",
            violations[0].rule
        );
        assert!(
            err.to_string().starts_with("help.toml: state.help[0]: "),
            "{err}"
        );
    }
}

/// `GOOD` with `from` replaced by `to`, as TOML and as its JSON twin.
fn both_formats(from: &str, to: &str) -> [Result<Scenario, ScenarioError>; 2] {
    assert!(GOOD.contains(from), "{from}");
    let toml_text = GOOD.replacen(from, to, 1);
    let mut json: serde_json::Value =
        serde_json::to_value(Scenario::from_toml_str(GOOD, "good.toml").unwrap()).unwrap();
    let (key, value) = to.split_once(" = ").unwrap();
    let value: serde_json::Value = serde_json::from_str(value).unwrap();
    let entry = if GOOD.find(from) < GOOD.find("[[task]]") {
        &mut json["agent"][0]
    } else {
        &mut json["task"][0]
    };
    entry[key] = value;
    [
        Scenario::from_toml_str(&toml_text, "s.toml"),
        Scenario::from_json_str(&json.to_string(), "s.json"),
    ]
}

#[test]
fn numbers_no_field_team_could_mean_are_refused_at_load_with_the_key_named() {
    for (from, to, rule) in [
        (
            "duration = 5.0",
            "duration = 1e308",
            "duration must be a number from 0 to 604800 s",
        ),
        ("duration = 5.0", "duration = 604800.5", "duration must be"),
        (
            "energy = 10.0",
            "energy = 1e308",
            "energy must be a number from 0 to 1000000000",
        ),
        (
            "energy = 400.0",
            "energy = 1.5e9",
            "energy must be a number from 0 to 1000000000",
        ),
        (
            "speed = 3.0",
            "speed = 5e-324",
            "speed must be a number from 0.001 to 50 m/s",
        ),
        ("speed = 3.0", "speed = 60.0", "speed must be"),
        (
            "energy_per_meter = 1.0",
            "energy_per_meter = 1e7",
            "energy_per_meter must be",
        ),
        (
            "position = [0.0, 0.0]",
            "position = [1e308, 0.0]",
            "position must be two numbers",
        ),
        (
            "position = [12.5, -3.0]",
            "position = [12.5, -100000.5]",
            "each from -100000 to 100000 m",
        ),
    ] {
        for (format, loaded) in ["toml", "json"].iter().zip(both_formats(from, to)) {
            let Err(ScenarioError::Invalid { violations, .. }) = &loaded else {
                panic!("{format}: {to} loaded: {loaded:?}")
            };
            assert_eq!(violations.len(), 1, "{format}: {violations:?}");
            assert!(
                violations[0].rule.contains(rule),
                "{format}: {to}: {}",
                violations[0].rule
            );
        }
    }
    let huge_value = GOOD.replace("value = 2.5", "value = 1e308");
    let err = Scenario::from_toml_str(&huge_value, "v.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("task \"t1\": value must be a number above 0 and at most 1000000"),
        "{err}"
    );
}

#[test]
fn the_edges_of_every_range_are_accepted() {
    for (from, to) in [
        ("speed = 3.0", "speed = 0.001"),
        ("speed = 3.0", "speed = 50.0"),
        ("duration = 5.0", "duration = 604800.0"),
        ("energy = 400.0", "energy = 1e9"),
        ("energy = 10.0", "energy = 0.0"),
        ("energy_per_meter = 1.0", "energy_per_meter = 1e6"),
        ("value = 2.5", "value = 1e6"),
        ("position = [0.0, 0.0]", "position = [-100000.0, 100000.0]"),
    ] {
        let text = GOOD.replacen(from, to, 1);
        assert!(Scenario::from_toml_str(&text, "s.toml").is_ok(), "{to}");
    }
}

#[test]
fn a_position_of_three_numbers_is_refused_in_toml_as_in_json() {
    for (from, to) in [
        ("position = [0.0, 0.0]", "position = [0.0, 0.0, 5.0]"),
        ("position = [12.5, -3.0]", "position = [12.5]"),
    ] {
        for (format, loaded) in ["toml", "json"].iter().zip(both_formats(from, to)) {
            let err = loaded.expect_err(to).to_string();
            assert!(
                err.contains("not a valid scenario") && err.contains("exactly two numbers [x, y]"),
                "{format}: {err}"
            );
        }
    }
}

#[test]
fn a_scenario_saved_as_json_loads_back_to_the_same_numbers() {
    // The scenario_toml fuzz target found a scenario whose JSON read back one unit in
    // the last place off (serde_json's fast float parsing, in the fuzz build); the
    // workspace now turns on its exact parsing (`float_roundtrip`). Numbers of that
    // kind must come back as they were saved.
    let mut s = builtin::scenario("thesis-base").expect("built-in");
    s.agents[2].energy = 1_000.044_444_444_444_4;
    s.agents[1].position = [-5.570_000_000_000_001, 9.51];
    let json = serde_json::to_string(&s).expect("JSON");
    let back = Scenario::from_json_str(&json, "round trip").expect("loads");
    assert_eq!(back, s, "{json}");
}

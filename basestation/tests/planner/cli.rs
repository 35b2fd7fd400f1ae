//! The `basestation` command line: plan, check-plan and scenario.

use std::process::Command;

fn basestation(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn plan_json_is_the_spec_output_and_check_plan_accepts_it() {
    let (ok, stdout, stderr) = basestation(&[
        "plan",
        "--scenario",
        "thesis-base",
        "--time-limit-ms",
        "200",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    for key in [
        "scenario",
        "tasks_done",
        "value",
        "makespan_s",
        "rescue_arrival_s",
        "elapsed_ms",
        "expansions",
        "partial_plans",
        "exhausted",
        "unassigned",
        "actions",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["actions"][0]["kind"], "goto");
    let dir = std::env::temp_dir().join(format!("basestation-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan_path = dir.join("plan.json");
    std::fs::write(&plan_path, &stdout).unwrap();
    let plan_arg = plan_path.to_str().unwrap();
    let (ok, out, err) = basestation(&[
        "check-plan",
        "--scenario",
        "thesis-base",
        "--plan",
        plan_arg,
    ]);
    assert!(ok && out.starts_with("valid: 6 tasks"), "{out}{err}");
    // Breaking the plan makes check-plan name the rule and fail.
    let broken = stdout.replacen("\"rover1\"", "\"rover9\"", 1);
    std::fs::write(&plan_path, broken).unwrap();
    let (ok, out, _) = basestation(&[
        "check-plan",
        "--scenario",
        "thesis-base",
        "--plan",
        plan_arg,
    ]);
    assert!(!ok && out.contains("unknown agent \"rover9\""), "{out}");
}

#[test]
fn the_readable_schedule_and_the_plot_are_written() {
    let dir = std::env::temp_dir().join(format!("basestation-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("plan.svg");
    let (ok, stdout, stderr) = basestation(&[
        "plan",
        "--scenario",
        "field-7",
        "--time-limit-ms",
        "100",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("cooperate on rock_sample with astronaut0, lab_rover"),
        "{stdout}"
    );
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert!(picture.starts_with("<svg") && picture.contains("lab_rover"));
}

#[test]
fn scenario_show_prints_a_file_that_plans_the_same_as_the_name() {
    let (ok, list, _) = basestation(&["scenario", "list"]);
    assert!(ok && list.lines().count() == basestation::planner::builtin::NAMES.len());
    let (ok, toml, _) = basestation(&["scenario", "show", "thesis-two-rovers"]);
    assert!(ok && toml.contains("[[agent]]"));
    let dir = std::env::temp_dir().join(format!("basestation-show-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("two.toml");
    std::fs::write(&file, toml).unwrap();
    let by_file = basestation(&[
        "plan",
        "--scenario",
        file.to_str().unwrap(),
        "--branching",
        "2",
        "--json",
    ])
    .1;
    let by_name = basestation(&[
        "plan",
        "--scenario",
        "thesis-two-rovers",
        "--branching",
        "2",
        "--json",
    ])
    .1;
    let makespan =
        |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap()["makespan_s"].clone();
    assert_eq!(makespan(&by_file), makespan(&by_name));
    let (ok, random, _) = basestation(&["scenario", "random", "--tasks", "9", "--seed", "4"]);
    assert!(ok && random.matches("[[task]]").count() == 9);
    let (ok, _, err) = basestation(&["plan", "--scenario", "no-such-thing"]);
    assert!(!ok && err.contains("built-ins are: thesis-base"), "{err}");
}

#[test]
fn plan_refuses_a_duration_no_field_team_could_mean_instead_of_printing_null() {
    let (ok, toml_text, _) = basestation(&["scenario", "show", "thesis-base"]);
    assert!(ok);
    let (at, _) = toml_text.match_indices("duration = ").next().unwrap();
    let line_end = at + toml_text[at..].find('\n').unwrap();
    let huge = format!(
        "{}duration = 1e308{}",
        &toml_text[..at],
        &toml_text[line_end..]
    );
    let dir = std::env::temp_dir().join(format!("basestation-huge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("huge.toml");
    std::fs::write(&path, huge).unwrap();
    let (ok, out, err) = basestation(&[
        "plan",
        "--scenario",
        path.to_str().unwrap(),
        "--time-limit-ms",
        "100",
        "--json",
    ]);
    assert!(!ok, "{out}");
    assert!(
        err.contains("duration must be a number from 0 to 604800 s, not 1e308"),
        "{err}"
    );
}

#[test]
fn check_plan_refuses_a_plan_for_another_scenario_and_prints_a_plain_zero() {
    let (ok, stdout, stderr) = basestation(&[
        "plan",
        "--scenario",
        "thesis-two-rovers",
        "--time-limit-ms",
        "100",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let dir = std::env::temp_dir().join(format!("basestation-other-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan_path = dir.join("plan.json");
    std::fs::write(&plan_path, &stdout).unwrap();
    let plan_arg = plan_path.to_str().unwrap();
    let check =
        |scenario: &str| basestation(&["check-plan", "--scenario", scenario, "--plan", plan_arg]);
    let (ok, out, err) = check("thesis-two-rovers");
    assert!(ok, "its own scenario accepts it: {out}{err}");
    let (ok, out, _) = check("thesis-base");
    assert!(!ok, "{out}");
    assert!(
        out.contains("the plan is for scenario \"thesis-two-rovers\", not \"thesis-base\""),
        "{out}"
    );
    // A plan doing nothing is worth 0, never "-0".
    let mut empty: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    empty["actions"] = serde_json::json!([]);
    empty["unassigned"] = serde_json::json!([]);
    empty["tasks_done"] = 0.into();
    empty["value"] = 0.0.into();
    empty["makespan_s"] = 0.0.into();
    std::fs::write(&plan_path, empty.to_string()).unwrap();
    let (ok, out, err) = check("thesis-two-rovers");
    assert!(
        ok && out.starts_with("valid: 0 tasks, value 0,"),
        "{out}{err}"
    );
}

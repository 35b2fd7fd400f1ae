//! Every fuzz target over its checked-in seeds and over truncations and byte flips
//! of them: the smoke run of the targets that needs no libFuzzer.

use std::path::PathBuf;

use workspace_fuzz::TARGETS;

/// Mutations tried per seed, of each kind.
const MUTATIONS: usize = 48;

fn seeds(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("seeds")
        .join(target);
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|entry| {
            let path = entry.expect("a seed entry").path();
            let bytes = std::fs::read(&path).expect("a readable seed");
            (
                path.file_name().unwrap().to_string_lossy().into_owned(),
                bytes,
            )
        })
        .collect();
    out.sort();
    out
}

/// Deterministic variations of a seed: cut at spread-out lengths, and one byte
/// changed at spread-out places (to a digit, a quote, a newline, a NUL, 0xFF).
fn mutations(seed: &[u8]) -> Vec<Vec<u8>> {
    let n = seed.len();
    let mut out = Vec::new();
    for i in 0..MUTATIONS.min(n) {
        out.push(seed[..i * n / MUTATIONS.min(n)].to_vec());
    }
    let swaps = [b'9', b'"', b'\n', 0, 0xFF, b'-'];
    for i in 0..MUTATIONS.min(n) {
        let mut m = seed.to_vec();
        let at = i * n / MUTATIONS.min(n);
        m[at] = swaps[i % swaps.len()];
        out.push(m);
    }
    out
}

fn run(target: &str) {
    let (_, body) = TARGETS
        .iter()
        .find(|(name, _)| *name == target)
        .expect("a target of that name");
    let seeds = seeds(target);
    assert!(!seeds.is_empty(), "{target} has no seeds");
    for (file, bytes) in &seeds {
        eprintln!("{target}: {file}");
        body(bytes);
        for m in mutations(bytes) {
            body(&m);
        }
    }
}

macro_rules! seeded {
    ($($test:ident => $target:literal),* $(,)?) => {$(
        #[test]
        fn $test() {
            run($target);
        }
    )*};
}

seeded! {
    scenario_toml_takes_its_seeds_and_their_mutations => "scenario_toml",
    scenario_json_takes_its_seeds_and_their_mutations => "scenario_json",
    mission_takes_its_seeds_and_their_mutations => "mission",
    rover_config_takes_its_seeds_and_their_mutations => "rover_config",
    world_takes_its_seeds_and_their_mutations => "world",
    gx1_stream_takes_its_seeds_and_their_mutations => "gx1_stream",
    sv203_reply_takes_its_seeds_and_their_mutations => "sv203_reply",
}

#[test]
fn every_target_has_a_test_here() {
    let tested = [
        "scenario_toml",
        "scenario_json",
        "mission",
        "rover_config",
        "world",
        "gx1_stream",
        "sv203_reply",
    ];
    for (name, _) in TARGETS {
        assert!(tested.contains(&name), "{name} has no seed test");
    }
}

/// A loader as the seed test calls it: the file's text in, its error as text out.
type Load = fn(&str) -> Result<(), String>;

/// The seeds named `valid-*` load, so the invariants past the loader run on them.
#[test]
fn the_valid_seeds_load() {
    let loads: [(&str, Load); 5] = [
        ("scenario_toml", |t| {
            basestation::Scenario::from_toml_str(t, "seed")
                .map(drop)
                .map_err(|e| e.to_string())
        }),
        ("scenario_json", |t| {
            basestation::Scenario::from_json_str(t, "seed")
                .map(drop)
                .map_err(|e| e.to_string())
        }),
        ("mission", |t| {
            let base = std::env::temp_dir().join(format!("mission-seed-{}", std::process::id()));
            std::fs::create_dir_all(&base).map_err(|e| e.to_string())?;
            let scenario =
                basestation::planner::builtin::scenario("thesis-base").ok_or("no thesis-base")?;
            std::fs::write(base.join("scenario.toml"), scenario.to_toml_string())
                .map_err(|e| e.to_string())?;
            let loaded = basestation::mission::Mission::from_toml_str(t, "seed", &base);
            let _ = std::fs::remove_dir_all(&base);
            loaded.map(drop).map_err(|e| e.to_string())
        }),
        ("rover_config", |t| {
            rover_fw::config::Config::parse(t)
                .map(drop)
                .map_err(|e| e.to_string())
        }),
        ("world", |t| {
            hal_sim::World::from_toml_str(t)
                .map(drop)
                .map_err(|e| e.to_string())
        }),
    ];
    for (target, load) in loads {
        let valid: Vec<_> = seeds(target)
            .into_iter()
            .filter(|(file, _)| file.starts_with("valid-"))
            .collect();
        assert!(!valid.is_empty(), "{target} has no valid- seed");
        for (file, bytes) in valid {
            let text = String::from_utf8(bytes).expect("a text seed");
            if let Err(e) = load(&text) {
                panic!("{target}/{file} does not load: {e}");
            }
        }
    }
}

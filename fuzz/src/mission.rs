//! The mission file (`basestation::mission`).
//!
//! A mission that loads must hold a valid scenario, one link per scenario agent in
//! scenario order, and timings that every timer built from them accepts: the link
//! server is built from it, as the base station does at start.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use basestation::link::LinkServer;
use basestation::mission::{Mission, TransportKind};
use basestation::mission_log::MissionLog;
use protocol::Framing;

use crate::scenario;

/// Arbitrary bytes as a mission file, relative paths taken from a folder holding one
/// scenario file, `scenario.toml`.
pub fn mission(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if reads_outside_the_base(text) {
        return;
    }
    let Ok(m) = Mission::from_toml_str(text, "fuzz-mission.toml", base()) else {
        return;
    };
    assert!(m.scenario.violations().is_empty());
    let ids: Vec<&str> = m.agents.iter().map(|a| a.id.as_str()).collect();
    let want: Vec<&str> = m.scenario.agents.iter().map(|a| a.id.as_str()).collect();
    assert_eq!(ids, want, "one link per scenario agent, in order");
    for a in &m.agents {
        assert!(
            a.transport != TransportKind::Serial || a.device.is_some(),
            "serial agent {} without a device",
            a.id
        );
        assert!(
            a.key.is_none() || a.framing == Framing::Binary,
            "signed agent {} on the text framing",
            a.id
        );
    }
    assert!((0.1..=1000.0).contains(&m.speedup));
    for s in [
        m.planner.initial_s,
        m.planner.emergency_s,
        m.planner.replan_s,
    ] {
        let _ = Mission::budget(s);
    }
    let monitor = &m.monitor;
    for (key, s) in [
        ("agent_timeout_s", monitor.agent_timeout_s),
        ("link_timeout_s", monitor.link_timeout_s),
        ("hello_timeout_s", monitor.hello_timeout_s),
        ("heartbeat_s", monitor.heartbeat_s),
        ("monitor period", 1.0 / monitor.rate_hz),
        ("late_window_s", monitor.late_window_s),
        ("late_replan_s", monitor.late_replan_s),
        ("team_timeout_s", monitor.team_timeout_s),
    ] {
        assert!(
            Duration::try_from_secs_f64(s).is_ok_and(|d| !d.is_zero()),
            "monitor {key} = {s} makes no timer"
        );
    }
    let (events, _) = tokio::sync::mpsc::channel(1);
    drop(LinkServer::new(&m, events, MissionLog::disabled()));
}

/// Whether the mission names a file outside the base folder (an absolute path or
/// one going up): the loader would read it, which is the operator's business and
/// no part of what is fuzzed here.
fn reads_outside_the_base(text: &str) -> bool {
    let Ok(table) = text.parse::<toml::Table>() else {
        return false;
    };
    let outside = |v: &toml::Value| {
        v.as_str()
            .is_some_and(|s| Path::new(s).has_root() || s.contains(".."))
    };
    table.get("scenario").is_some_and(outside)
        || table
            .get("agent")
            .and_then(toml::Value::as_array)
            .is_some_and(|agents| {
                agents
                    .iter()
                    .any(|a| a.get("key_file").is_some_and(outside))
            })
}

/// The folder relative paths are taken from, made once per process.
fn base() -> &'static Path {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mission-fuzz-{}", std::process::id()));
        let scenario = basestation::planner::builtin::scenario("thesis-base")
            .expect("thesis-base is built in");
        scenario::check_loaded(&scenario);
        std::fs::create_dir_all(&dir).expect("a temporary folder for the fuzz base");
        std::fs::write(dir.join("scenario.toml"), scenario.to_toml_string())
            .expect("the base folder's scenario file");
        dir
    })
}

use super::*;

fn load(text: &str) -> Result<Mission, MissionError> {
    Mission::from_toml_str(text, "test.toml", Path::new("."))
}

#[test]
fn a_minimal_mission_gets_every_default() {
    let m = load("scenario = \"thesis-base\"\n").unwrap();
    assert_eq!(m.agents.len(), m.scenario.agents.len());
    assert!(
        m.agents
            .iter()
            .all(|a| a.transport == TransportKind::Tcp && a.framing == Framing::Binary)
    );
    assert_eq!(m.planner.emergency_s, 0.5);
    assert_eq!(m.monitor.agent_timeout_s, 2.0);
}

#[test]
fn an_unknown_agent_is_named_in_the_error() {
    let err = load("scenario = \"thesis-base\"\n[[agent]]\nid = \"nobody\"\n").unwrap_err();
    assert!(err.to_string().contains("agent[0].id"), "{err}");
}

#[test]
fn a_serial_agent_without_a_device_is_refused() {
    let text = "scenario = \"thesis-base\"\n[[agent]]\nid = \"rover1\"\ntransport = \"serial\"\n";
    let err = load(text).unwrap_err();
    assert!(err.to_string().contains("agent[0].device"), "{err}");
}

#[test]
fn a_key_on_a_text_link_is_refused() {
    let text = "scenario = \"thesis-base\"\n[[agent]]\nid = \"rover1\"\nframing = \"text\"\nkey_file = \"k\"\n";
    let err = load(text).unwrap_err();
    assert!(err.to_string().contains("key_file"), "{err}");
}

#[test]
fn bad_budgets_and_timeouts_name_their_key() {
    let err = load("scenario = \"thesis-base\"\n[planner]\nemergency_s = 0\n").unwrap_err();
    assert!(err.to_string().contains("planner.emergency_s"), "{err}");
    let err = load("scenario = \"thesis-base\"\n[monitor]\nheartbeat_s = 5\n").unwrap_err();
    assert!(err.to_string().contains("monitor.heartbeat_s"), "{err}");
}

#[test]
fn timer_values_that_would_overflow_are_refused_at_load() {
    for (key, value) in [
        ("rate_hz", "1e10"),
        ("hello_timeout_s", "1e300"),
        ("agent_timeout_s", "inf"),
        ("link_timeout_s", "nan"),
    ] {
        let text = format!("scenario = \"thesis-base\"\n[monitor]\n{key} = {value}\n");
        let err = load(&text).unwrap_err();
        assert!(err.to_string().contains(&format!("monitor.{key}")), "{err}");
    }
    let text = "scenario = \"thesis-base\"\n[monitor]\nteam_timeout_s = 0\n";
    let err = load(text).unwrap_err();
    assert!(err.to_string().contains("monitor.team_timeout_s"), "{err}");
    let text = "scenario = \"thesis-base\"\n[monitor]\nlink_timeout_s = 3.0\n";
    let err = load(text).unwrap_err();
    assert!(err.to_string().contains("monitor.link_timeout_s"), "{err}");
}

#[test]
fn a_key_file_readable_by_others_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("mission-key-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("rover1.key");
    std::fs::write(&key, [7u8; 32]).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let text =
        "scenario = \"thesis-base\"\n[[agent]]\nid = \"rover1\"\nkey_file = \"rover1.key\"\n";
    let err = Mission::from_toml_str(text, "m.toml", &dir).unwrap_err();
    assert!(err.to_string().contains("chmod 600"), "{err}");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let m = Mission::from_toml_str(text, "m.toml", &dir).unwrap();
    assert!(m.agent("rover1").and_then(|a| a.key.as_ref()).is_some());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn scripted_events_parse_by_kind() {
    let text = "scenario = \"thesis-base\"\n[[sim.event]]\nagent = \"astronaut0\"\nat_s = 12.0\nkind = \"emergency\"\n[[sim.event]]\nagent = \"astronaut0\"\nat_s = 20.0\nkind = { tool_help = \"DRILLING\" }\n";
    let m = load(text).unwrap();
    assert_eq!(m.sim.events[0].kind, SimEventKind::Emergency);
    assert_eq!(
        m.sim.events[1].kind,
        SimEventKind::ToolHelp("DRILLING".into())
    );
}

#[test]
fn the_documented_example_mission_loads() {
    let text = include_str!("../../examples/mission.toml");
    let m = load(text).unwrap();
    assert_eq!(m.agent("rover2").map(|a| a.framing), Some(Framing::Text));
    assert_eq!(m.sim.events.len(), 1);
    assert!(m.log.is_some());
}

#[test]
fn a_mission_whose_key_file_is_a_fifo_fails_to_load_instead_of_hanging() {
    let dir = std::env::temp_dir().join(format!("mission-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("rover1.key");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    let text =
        "scenario = \"thesis-base\"\n[[agent]]\nid = \"rover1\"\nkey_file = \"rover1.key\"\n";
    let (tx, rx) = std::sync::mpsc::channel();
    let base = dir.clone();
    std::thread::spawn(move || {
        let _ = tx.send(Mission::from_toml_str(text, "m.toml", &base).map(|_| ()));
    });
    let got = rx
        .recv_timeout(std::time::Duration::from_secs(5))
        .expect("the mission load returned instead of blocking on the FIFO");
    let err = got.unwrap_err();
    assert!(err.to_string().contains("agent[0].key_file"), "{err}");
    assert!(err.to_string().contains("not a regular file"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

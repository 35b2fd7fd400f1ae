//! `run`, `demo` and `sim-agent` as processes. They end on SIGTERM (what `timeout`,
//! `kill` and systemd send) as they do on Ctrl-C: the mission log gets its end record
//! and its footer, and the process exits cleanly. `run` on port 0 tells the port the
//! system picked.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// Longest a command may take to show it is up, or to end after the signal.
const PATIENCE: Duration = Duration::from_secs(60);

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("basestation-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch directory");
    dir
}

fn start(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("basestation starts")
}

/// Reads `from` line by line on a thread; the lines arrive on the receiver.
fn lines(from: impl Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(from).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Waits for a line containing `needle`; every line seen so far on failure.
fn wait_for(rx: &mpsc::Receiver<String>, needle: &str) -> Result<String, Vec<String>> {
    let mut seen = Vec::new();
    while let Ok(line) = rx.recv_timeout(PATIENCE) {
        if line.contains(needle) {
            return Ok(line);
        }
        seen.push(line);
    }
    Err(seen)
}

fn terminate(child: &Child) {
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok, "SIGTERM was delivered");
}

/// The exit status within [`PATIENCE`], or `None` (the child is then killed).
fn exit_within(child: &mut Child) -> Option<ExitStatus> {
    let deadline = std::time::Instant::now() + PATIENCE;
    while std::time::Instant::now() < deadline {
        if let Some(status) = child.try_wait().expect("wait") {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// `log summary` of `log`: it must read the end record, and not report a cut file.
fn assert_log_ends_cleanly(log: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_basestation"))
        .args(["log", "summary", log.to_str().expect("utf-8 path")])
        .output()
        .expect("log summary runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("\nend: {"), "no end record:\n{text}");
    assert!(
        !text.contains("ends early"),
        "the log is cut short:\n{text}"
    );
}

fn pipes(child: &mut Child) -> (ChildStdout, ChildStderr) {
    (
        child.stdout.take().expect("stdout"),
        child.stderr.take().expect("stderr"),
    )
}

#[test]
fn run_ends_on_sigterm_with_the_log_footer_written() {
    let dir = scratch("sigterm-run");
    let mission = dir.join("mission.toml");
    std::fs::write(
        &mission,
        "scenario = \"thesis-base\"\nlisten = \"127.0.0.1:0\"\nlog = \"mission.mcap\"\n",
    )
    .expect("mission file");
    let mut child = start(&["run", "--mission", mission.to_str().unwrap(), "--ui", "off"]);
    let (_out, err) = pipes(&mut child);
    let err = lines(err);
    if let Err(seen) = wait_for(&err, "listening for agents on") {
        let _ = child.kill();
        panic!("run never listened: {seen:#?}");
    }
    terminate(&child);
    let status = exit_within(&mut child).expect("run ends after SIGTERM");
    assert!(status.success(), "{status:?}");
    assert_log_ends_cleanly(&dir.join("mission.mcap"));
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|p| {
            // `pid (comm) state ppid ...`: the command may hold spaces, so after ')'.
            std::fs::read_to_string(format!("/proc/{p}/stat"))
                .ok()
                .and_then(|stat| {
                    let rest = stat.rsplit_once(')')?.1.to_owned();
                    rest.split_whitespace().nth(1)?.parse::<u32>().ok()
                })
                == Some(pid)
        })
        .collect()
}

#[test]
fn run_on_port_0_prints_the_port_it_bound_and_agents_reach_it() {
    let dir = scratch("listen-0");
    let mission = dir.join("mission.toml");
    std::fs::write(
        &mission,
        "scenario = \"thesis-base\"\nlisten = \"127.0.0.1:0\"\n",
    )
    .expect("mission file");
    let mut child = start(&["run", "--mission", mission.to_str().unwrap(), "--ui", "off"]);
    let (_out, err) = pipes(&mut child);
    let err = lines(err);
    let line = match wait_for(&err, "listening for agents on") {
        Ok(line) => line,
        Err(seen) => {
            let _ = child.kill();
            panic!("run never listened: {seen:#?}");
        }
    };
    let addr = line
        .rsplit(' ')
        .next()
        .and_then(|a| a.parse::<std::net::SocketAddr>().ok());
    let reached = addr
        .filter(|a| a.port() != 0)
        .map(std::net::TcpStream::connect);
    terminate(&child);
    let status = exit_within(&mut child).expect("run ends after SIGTERM");
    assert!(status.success(), "{status:?}");
    let addr = addr.unwrap_or_else(|| panic!("no address at the end of {line:?}"));
    assert_ne!(
        addr.port(),
        0,
        "the port bound, not the one asked for: {line}"
    );
    assert!(
        reached.is_some_and(|r| r.is_ok()),
        "an agent connects to {addr}"
    );
}

#[test]
fn demo_ends_on_sigterm_with_the_log_footer_written_and_no_child_left() {
    let dir = scratch("sigterm-demo");
    let log = dir.join("demo.mcap");
    // The real rover's mission runs at 1x and lasts about 40 s without the scripted
    // emergency; the signal comes early, and the demo must end well before that.
    let mut child = start(&[
        "demo",
        "--emergency-at",
        "none",
        "--ui",
        "off",
        "--log",
        log.to_str().unwrap(),
    ]);
    let (out, _err) = pipes(&mut child);
    let out = lines(out);
    let devices = match wait_for(&out, "starting hal-sim's devices in ") {
        Ok(line) => PathBuf::from(line.rsplit_once(" in ").expect("a directory").1),
        Err(seen) => {
            let _ = child.kill();
            panic!("the demo never started hal-sim: {seen:#?}");
        }
    };
    if let Err(seen) = wait_for(&out, "plan (Initial)") {
        let _ = child.kill();
        panic!("the demo never planned: {seen:#?}");
    }
    let children = children_of(child.id());
    assert_eq!(children.len(), 2, "hal-sim and rover-fw run: {children:?}");
    assert!(devices.join("sv203").exists(), "hal-sim's ports are up");
    let signalled = std::time::Instant::now();
    terminate(&child);
    let status = exit_within(&mut child).expect("demo ends after SIGTERM");
    let took = signalled.elapsed();
    assert!(status.success(), "{status:?}");
    // Children get SIGTERM, then SIGKILL after 5 s: well under the mission's 40 s.
    assert!(
        took < Duration::from_secs(15),
        "ended {took:?} after the signal"
    );
    assert!(
        wait_for(&out, "tasks done:").is_ok(),
        "the demo prints its summary"
    );
    assert_log_ends_cleanly(&log);
    let alive: Vec<u32> = children
        .into_iter()
        .filter(|p| Path::new(&format!("/proc/{p}")).exists())
        .collect();
    assert!(alive.is_empty(), "children left running: {alive:?}");
    assert!(
        !devices.exists(),
        "the device directory {} is removed",
        devices.display()
    );
}

#[test]
fn sim_agent_ends_on_sigterm_as_on_ctrl_c() {
    let dir = scratch("sigterm-sim");
    let mission = dir.join("mission.toml");
    std::fs::write(&mission, "scenario = \"thesis-base\"\n").expect("mission file");
    // Nothing listens there: the agent keeps trying to connect.
    let mut child = start(&[
        "sim-agent",
        "--mission",
        mission.to_str().unwrap(),
        "--agent",
        "rover1",
        "--connect",
        "127.0.0.1:9",
    ]);
    let (_out, err) = pipes(&mut child);
    let err = lines(err);
    if let Err(seen) = wait_for(&err, "rover1: connecting to 127.0.0.1:9") {
        let _ = child.kill();
        panic!("sim-agent never started: {seen:#?}");
    }
    terminate(&child);
    let status = exit_within(&mut child).expect("sim-agent ends after SIGTERM");
    assert!(status.success(), "{status:?}");
    assert!(
        wait_for(&err, "rover1: Stopped").is_ok(),
        "it says it stopped"
    );
}

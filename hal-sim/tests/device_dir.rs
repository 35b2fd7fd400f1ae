//! The device directory: a start that fails leaves nothing behind in it, and a
//! second simulator cannot take it over from a running one.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hal_sim::{Simulator, StartOptions, World};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hal-sim-d-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// An existing directory whose `control.sock` would be 108 bytes: one too many.
fn dir_too_long_for_a_socket(name: &str) -> PathBuf {
    let base = temp_dir(name);
    let want = 108 - "/control.sock".len();
    let pad = want
        .checked_sub(base.as_os_str().len() + 1)
        .expect("the temp dir is short enough to pad");
    let dir = base.join("d".repeat(pad));
    std::fs::create_dir_all(&dir).expect("long dir");
    assert_eq!(dir.join("control.sock").as_os_str().len(), 108);
    dir
}

fn start_in(dir: &Path) -> Result<Simulator, hal_sim::SimError> {
    Simulator::start(StartOptions {
        dir: dir.to_path_buf(),
        world: World::default(),
        seed: 5,
    })
}

/// The names in `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_dir_too_long_for_a_socket_is_refused_naming_dir_and_leaves_no_links() {
    let dir = dir_too_long_for_a_socket("long");
    let err = start_in(&dir)
        .err()
        .expect("a 108-byte socket path is refused")
        .to_string();
    assert!(
        err.contains("--dir") && err.contains(&dir.display().to_string()),
        "{err}"
    );
    assert!(!err.contains('\n'), "{err}");
    assert_eq!(entries(&dir), Vec::<String>::new());
}

#[test]
fn a_start_that_fails_at_a_socket_removes_the_links_it_made_and_keeps_the_file_in_the_way() {
    let dir = temp_dir("socket-in-the-way");
    std::fs::write(dir.join("counter.sock"), b"not a socket").expect("write");
    let err = start_in(&dir)
        .err()
        .expect("a file in the socket's place fails the start")
        .to_string();
    assert!(err.contains("counter.sock"), "{err}");
    assert_eq!(entries(&dir), ["counter.sock"]);
    assert_eq!(
        std::fs::read(dir.join("counter.sock")).expect("still there"),
        b"not a socket"
    );
}

#[test]
fn a_start_that_fails_at_the_second_link_removes_the_first() {
    let dir = temp_dir("link-in-the-way");
    std::fs::write(dir.join("gx1"), b"mine").expect("write");
    let err = start_in(&dir)
        .err()
        .expect("a file in the link's place fails the start")
        .to_string();
    assert!(err.contains("gx1"), "{err}");
    assert_eq!(entries(&dir), ["gx1"]);
}

#[test]
fn the_binary_refuses_a_dir_too_long_for_a_socket_in_one_line_and_leaves_it_empty() {
    let dir = dir_too_long_for_a_socket("bin-long");
    let out = Command::new(env!("CARGO_BIN_EXE_hal-sim"))
        .arg("--dir")
        .arg(&dir)
        .output()
        .expect("run hal-sim");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.lines().count() == 1 && err.contains("--dir") && err.contains("108 bytes"),
        "{err}"
    );
    assert_eq!(entries(&dir), Vec::<String>::new());
}

#[test]
fn a_second_simulator_in_the_same_dir_is_refused_naming_the_first_ones_pid() {
    let dir = temp_dir("second");
    let first = start_in(&dir).expect("the first starts");
    let before = entries(&dir);
    let err = start_in(&dir)
        .err()
        .expect("the second is refused")
        .to_string();
    assert!(
        err.contains(&format!("pid {}", std::process::id()))
            && err.contains("--dir")
            && err.contains(&dir.display().to_string()),
        "{err}"
    );
    // The refusal took nothing from the first: same entries, and its sockets answer.
    assert_eq!(entries(&dir), before);
    std::os::unix::net::UnixStream::connect(&first.paths().control)
        .expect("the first's control socket still answers");
    first.stop();
    assert_eq!(entries(&dir), Vec::<String>::new());
    start_in(&dir).expect("the directory is free once the first stopped");
}

/// A child process killed when the test ends, passed or failed.
struct Running(std::process::Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts the binary on `dir` and waits for its JSON line.
fn spawn_binary(dir: &Path) -> Running {
    let mut child = Command::new(env!("CARGO_BIN_EXE_hal-sim"))
        .arg("--dir")
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn hal-sim");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("its JSON line");
    let child = Running(child);
    assert!(line.contains("control.sock"), "{line}");
    child
}

#[test]
fn the_lock_of_a_killed_simulator_does_not_block_the_next_one() {
    let dir = temp_dir("killed");
    let mut first = spawn_binary(&dir);
    let pid = first.0.id();
    let err = start_in(&dir)
        .err()
        .expect("refused while the first runs")
        .to_string();
    assert!(err.contains(&format!("pid {pid}")), "{err}");
    // SIGKILL: no clean-up at all, the lock file and the links stay behind.
    first.0.kill().expect("kill");
    first.0.wait().expect("reap");
    let lock = dir.join("hal-sim.lock");
    assert_eq!(
        std::fs::read_to_string(&lock)
            .expect("the stale lock file")
            .trim(),
        pid.to_string()
    );
    let next = start_in(&dir).expect("a dead owner's lock does not block");
    assert_eq!(
        std::fs::read_to_string(&lock).expect("lock file").trim(),
        std::process::id().to_string()
    );
    // The dead one's stale link and socket were replaced by live ones.
    std::fs::metadata(&next.paths().sv203).expect("the link names a live pty");
    std::os::unix::net::UnixStream::connect(&next.paths().control).expect("control answers");
}

#[test]
fn the_binary_refuses_a_dir_in_use_in_one_line_naming_the_pid() {
    let dir = temp_dir("bin-second");
    let first = start_in(&dir).expect("the first starts");
    let mut second = Running(
        Command::new(env!("CARGO_BIN_EXE_hal-sim"))
            .arg("--dir")
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn hal-sim"),
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(status) = second.0.try_wait().expect("wait") {
            break status;
        }
        assert!(Instant::now() < deadline, "the second hal-sim kept running");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(1));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut second.0.stderr.take().expect("stderr"), &mut err)
        .expect("stderr");
    assert!(
        err.lines().count() == 1 && err.contains(&format!("pid {}", std::process::id())),
        "{err}"
    );
    assert!(first.paths().sv203.exists(), "the first's link is gone");
}

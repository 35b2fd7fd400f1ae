//! The device directory: a start that fails leaves nothing behind in it.

use std::path::{Path, PathBuf};
use std::process::Command;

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

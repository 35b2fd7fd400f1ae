//! `hal-sim dataset`, from outside the process.

use std::path::PathBuf;
use std::process::Command;

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hal-sim-dsb-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn dataset(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hal-sim"))
        .arg("dataset")
        .args(args)
        .output()
        .expect("run hal-sim dataset")
}

#[test]
fn the_dataset_command_writes_each_frame_and_its_labels_and_sums_them_up_in_one_line() {
    let out = out_dir("two");
    let run = dataset(&[
        "--out",
        &out.to_string_lossy(),
        "--frames",
        "2",
        "--seed",
        "4",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).expect("a JSON line");
    assert_eq!(
        (&summary["frames"], &summary["width"], &summary["cell_px"]),
        (&2.into(), &640.into(), &16.into())
    );
    assert_eq!(summary["cells"], 2 * 40 * 30);
    for name in [
        "frame_0000.ppm",
        "frame_0000.json",
        "frame_0001.ppm",
        "frame_0001.json",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_dataset_command_refuses_a_bad_option_in_one_line_and_writes_nothing() {
    let out = out_dir("bad");
    for (args, says) in [
        (vec!["--frames", "100001"], "--frames 100001"),
        (vec!["--frames", "1", "--cell-px", "12"], "--cell-px 12"),
    ] {
        let mut all = vec!["--out", out.to_str().expect("utf-8 temp dir")];
        all.extend(args);
        let run = dataset(&all);
        assert_eq!(run.status.code(), Some(1));
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.lines().count() == 1 && err.contains(says), "{err}");
        assert!(!out.exists(), "a refused run created {}", out.display());
    }
}

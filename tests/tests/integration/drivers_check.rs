//! `rover-fw check` against hal-sim, with the example `sim.toml` unedited.

use std::path::Path;

use rover_fw::app::check;
use rover_fw::config::Config;

use super::drivers_harness::{quiet_world, start};

const SIM_TOML: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../rover-fw/examples/sim.toml");

#[test]
fn check_reports_all_three_simulated_devices_as_answering() {
    let rig = start("check-all", quiet_world());
    let config = Config::load(Path::new(SIM_TOML), Some(&rig.dir)).expect("sim.toml loads");
    let reports = check::check_all(&config);
    let text: String = reports.iter().map(ToString::to_string).collect();
    assert_eq!(reports.len(), 3, "{text}");
    assert!(reports.iter().all(|r| r.answered), "{text}");
    assert!(text.contains("firmware 3.1.03"), "{text}");
    assert!(text.contains("board 2: servos 1-8 at 128"), "{text}");
    assert!(text.contains("wheel counters"), "{text}");
}

#[test]
fn check_names_the_device_that_does_not_answer_and_why() {
    let rig = start("check-missing", quiet_world());
    let mut config = Config::load(Path::new(SIM_TOML), Some(&rig.dir)).expect("sim.toml loads");
    config.imu.path = rig.dir.join("no-such-imu");
    let reports = check::check_all(&config);
    let imu = reports
        .iter()
        .find(|r| r.device == "imu")
        .expect("imu reported");
    assert!(!imu.answered);
    let error = imu
        .error
        .as_ref()
        .map(ToString::to_string)
        .unwrap_or_default();
    assert!(
        error.contains("no-such-imu") && error.contains("check the path"),
        "{error}"
    );
    assert!(reports.iter().filter(|r| r.answered).count() == 2);
}

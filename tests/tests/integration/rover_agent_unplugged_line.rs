//! Issue 16 #13: after the SV203 line is unplugged mid-drive, `rover-fw drive`
//! said "stopped by the failsafe" while the rover drove on (the boards keep their
//! last targets when their line dies). The failsafe's record must be what
//! happened: the stop could not be sent, and the report says so.

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use hal_sim::{Device, Simulator, StartOptions, World};
use rover_fw::app::drive_command::run_drive;
use rover_fw::config::Config;
use rover_fw::nav::Point;
use rover_fw::runtime::drive_path::DriveFailure;

const SIM_CONFIG: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../rover-fw/examples/sim.toml"
));

#[test]
fn a_drive_whose_servo_line_is_unplugged_reports_that_the_stop_could_not_be_sent() {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("ra-unplug-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("test directory");
    let sim = Simulator::start(StartOptions {
        dir: dir.clone(),
        world: World::default(),
        seed: 5,
    })
    .expect("simulator starts");
    let mut config = Config::parse(SIM_CONFIG).expect("valid");
    config.relocate_devices(&dir);
    config.nav.heading.bias_calibration_s = 0.5;
    let summary = std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(Duration::from_secs(4));
            sim.unplug(Device::Sv203);
        });
        run_drive(&config, Some(&dir), &[Point::new(3.0, 0.0)])
    })
    .expect("the drive runs");
    let failure = summary.outcome.failure.clone().expect("not completed");
    let text = failure.to_string();
    println!("unplugged line: {text}");
    assert!(
        matches!(failure, DriveFailure::StopNotSent { .. }),
        "{failure:?}"
    );
    assert!(text.contains("could not be sent"), "{text}");
    assert!(!summary.report.stop_sent);
    let json = serde_json::to_value(summary.report).expect("report");
    assert_eq!(json["stop_sent"], serde_json::Value::Bool(false));
    // hal-sim's truth agrees with the record: the boards kept driving.
    let truth = sim.truth();
    assert!(
        truth.speed_mps > 0.04,
        "the rover is still driving: {truth:?}"
    );
    let driving = (1..=6)
        .filter_map(|s| sim.servo_position(1, s))
        .all(|p| p > 138);
    assert!(driving, "the boards hold their driving targets");
    sim.stop();
    let _ = std::fs::remove_dir_all(&dir);
}

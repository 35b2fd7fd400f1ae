//! Return to base (thesis 7.3) against hal-sim on ptys, in real time:
//! `rover-fw navigate --base` in hal-sim's built-in world (two red cups and the
//! orange ball 3 m ahead) drives to a goal 1.5 m short of the ball, then finds
//! the ball with the cameras and drives up to it.

use std::time::Instant;

use hal_sim::{ObjectKind, World};
use rover_fw::app::base::beacon_config;
use rover_fw::app::navigate::run_navigate_to;
use rover_fw::config::Config;
use rover_fw::nav::Point;

use super::sim_rig::{self, Rig};

/// The base goal: 1.5 m short of the built-in ball at (3, 0), 0.4 m from the
/// cup at (1.5, 0.3), and with the cup at (2.2, -0.4) 0.35 m from the line on
/// to the ball.
const GOAL: Point = Point::new(1.5, -0.1);

fn start(world: World) -> Rig {
    sim_rig::start("nav-base", world, 5)
}

/// The sim config with hal-sim's cameras, at a traverse speed that fits the
/// test's time.
fn config(rig: &Rig) -> Config {
    let mut config = rig.config_with_cameras();
    config.nav.goal.cruise_speed_mps = 0.12;
    config.nav.heading.bias_calibration_s = 0.5;
    config.navigation.unknown_speed_mps = 0.12;
    config.navigation.slow_speed_mps = 0.12;
    config.agent.arrival_tolerance_m = 0.25;
    config
}

#[test]
fn navigate_to_the_base_finds_the_built_in_worlds_ball_and_stops_at_it_without_a_collision() {
    let world = World::default();
    assert!(
        world.objects.iter().any(|o| o.kind == ObjectKind::Ball),
        "the built-in world has the ball"
    );
    let rig = start(world);
    let config = config(&rig);
    let stop_distance_m = beacon_config(&config)
        .expect("the sim config's beacon settings are valid")
        .stop_distance_m;
    let began = Instant::now();
    let report = run_navigate_to(&config, Some(&rig.dir), GOAL, None, true).expect("navigate runs");
    println!(
        "base test ({:.1} s): {}",
        began.elapsed().as_secs_f64(),
        serde_json::to_string(&report).expect("report serialises")
    );
    let beacon = report.beacon.as_ref().expect("the beacon phase ran");
    assert!(beacon.done, "{:?}", beacon.reason);
    assert!(report.reached, "{:?}", report.reason);
    assert!(beacon.sightings > 0);
    let distance = beacon
        .ball_distance_m
        .expect("the simulator gives the ball");
    assert!(
        (distance - stop_distance_m).abs() <= 0.1,
        "stopped {distance:.3} m from the ball, the seeker stops at {stop_distance_m} m"
    );
    assert_eq!(report.collisions, Some(0), "hal-sim counted collisions");
    assert_eq!(rig.sim.truth().collisions, 0, "and says so itself");
    assert!(report.stop_sent);
}

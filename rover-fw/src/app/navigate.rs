//! `rover-fw navigate --goal x,y`: one Goto through the navigation loop alone, on
//! the real devices (or hal-sim's ptys and cameras), and the JSON line it prints
//! last: whether the goal was reached, the believed and true poses, the re-plans,
//! the closest approach to an obstacle and hal-sim's collision count.
//!
//! The closest approach is the true one when the simulator's truth is there (the
//! rover's reference point to the nearest object's edge, sampled every 100 ms),
//! else the navigation map's (cell centre to the nearest obstacle cell's centre).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context as _;
use serde::Serialize;

use super::base::{BeaconReport, camera_to_ball_m, run_beacon_phase};
use super::devices::Devices;
use super::drive::ReportPose;
use super::nav_setup::start_nav_loop;
use super::truth::{WorldTruth, query_world_truth};
use crate::config::Config;
use crate::nav::{Point, Pose};
use crate::navigation::{NavLoop, NavPhase};
use crate::perception::map_file::save_map;
use crate::runtime::clock::{Clock, SystemClock};
use crate::runtime::drive_path::{STOP_SETTLE, measure_gyro_bias, time_limit};
use crate::runtime::shared::Shared;
use crate::runtime::stack::NavStack;

/// How often the command looks at the loop and the simulator's truth.
const WATCH_PERIOD: Duration = Duration::from_millis(100);

/// The last line `rover-fw navigate` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NavigateReport {
    /// The goal was reached (within `agent.arrival_tolerance_m`).
    pub reached: bool,
    /// Why not, when not.
    pub reason: Option<String>,
    /// Where the rover believes it is, start frame.
    pub believed: ReportPose,
    /// Where the simulator says it is, start frame (`null` without one).
    pub truth: Option<ReportPose>,
    /// Plans made while driving a path (blocked or used up).
    pub replans: u32,
    /// Believed positions `[x, y]` where the re-plans were made.
    pub replans_at: Vec<[f64; 2]>,
    /// Plans made in all.
    pub plans: u32,
    /// Least distance to an obstacle over the run, metres.
    pub closest_approach_m: Option<f64>,
    /// `"truth"` or `"map"`: where `closest_approach_m` comes from.
    pub closest_approach_from: &'static str,
    /// Collisions in hal-sim's truth during the run (`null` without it).
    pub collisions: Option<u64>,
    /// Navigation cycles run and their mean rate, Hz.
    pub cycles: u64,
    /// Camera frames left off the map because the rover moved too far (over 2
    /// degrees or 3 cm) while they were taken.
    pub frames_dropped: u64,
    /// Mean navigation cycle rate, Hz.
    pub loop_hz: f64,
    /// Mean and largest capture + detection + mapping time per cycle, ms.
    pub perceive_ms: [f64; 2],
    /// Mean and largest planning time of a cycle that planned, ms.
    pub plan_ms: [f64; 2],
    /// Whether the last stop reached the servo boards.
    pub stop_sent: bool,
    /// The beacon phase at the base (`null` when the goal is not the base or was
    /// not reached).
    pub beacon: Option<BeaconReport>,
}

/// What the command watches on the simulator: the start pose and collision
/// count, and the closest approach so far.
struct TruthWatch {
    socket: Option<std::path::PathBuf>,
    start: Option<WorldTruth>,
    last: Option<WorldTruth>,
    closest_m: Option<f64>,
}

impl TruthWatch {
    fn new(device_dir: Option<&Path>) -> Self {
        let socket = device_dir
            .map(|dir| dir.join("control.sock"))
            .filter(|path| path.exists());
        let mut watch = Self {
            socket,
            start: None,
            last: None,
            closest_m: None,
        };
        watch.start = watch.read();
        watch
    }

    fn read(&mut self) -> Option<WorldTruth> {
        let truth = query_world_truth(self.socket.as_deref()?, Duration::from_secs(2))
            .map_err(|err| tracing::warn!(%err, "no ground truth"))
            .ok()?;
        if let Some(d) = truth.clearance_m() {
            self.closest_m = Some(self.closest_m.map_or(d, |c| c.min(d)));
        }
        self.last = Some(truth.clone());
        Some(truth)
    }

    fn collisions(&self) -> Option<u64> {
        let (start, last) = (self.start.as_ref()?, self.last.as_ref()?);
        Some(
            last.collisions?
                .saturating_sub(start.collisions.unwrap_or(0)),
        )
    }

    /// The last true pose seen from where the rover started.
    fn pose(&self) -> Option<Pose> {
        Some(
            self.last
                .as_ref()?
                .pose
                .relative_to(self.start.as_ref()?.pose),
        )
    }
}

/// Opens the devices of `config`, drives to `goal` (start frame) through the
/// navigation loop and reports; the truth from `device_dir/control.sock` when a
/// simulator serves one. The obstacle map is saved to `map_out` (ROS map_server
/// YAML) when given.
pub fn run_navigate(
    config: &Config,
    device_dir: Option<&Path>,
    goal: Point,
    map_out: Option<&Path>,
) -> anyhow::Result<NavigateReport> {
    run_navigate_to(config, device_dir, goal, map_out, false)
}

/// [`run_navigate`], and when `base` is set and the goal was reached, the beacon
/// phase there ([`super::base`]): the goal is reached only when it ends done.
pub fn run_navigate_to(
    config: &Config,
    device_dir: Option<&Path>,
    goal: Point,
    map_out: Option<&Path>,
    base: bool,
) -> anyhow::Result<NavigateReport> {
    if !config.navigation.enabled {
        anyhow::bail!("navigation.enabled is false: navigate needs the navigation loop");
    }
    let mut nav = config.nav_settings();
    let Devices {
        servos,
        mut imu,
        odometry,
    } = Devices::open(config).context("cannot start navigate")?;
    let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
    measure_gyro_bias(&mut imu, clock.as_ref(), &mut nav).context("cannot start navigate")?;
    let line = servos.line();
    let stack = NavStack::new(&nav, Pose::default(), imu, odometry, servos);
    let shared = Arc::clone(&stack.shared);
    let done = Arc::new(AtomicBool::new(false));
    let loops = {
        let (clock, shared, done) = (Arc::clone(&clock), Arc::clone(&shared), Arc::clone(&done));
        std::thread::Builder::new()
            .name("nav-loops".into())
            .spawn(move || {
                stack
                    .loops
                    .run_threaded(clock, shared, Duration::from_millis(20), move |_| {
                        done.load(Ordering::Acquire)
                    })
            })
            .context("cannot start the navigation stack's loops")?
    };
    let beacon_line = line.clone();
    let result = start_nav_loop(config, Arc::clone(&shared), line, Arc::clone(&clock))
        .and_then(|nav_loop| {
            let nav_loop = nav_loop.context(
                "navigate needs the cameras: set camera.backend = \"sim\" (hal-sim's control.sock) or \"v4l2\"",
            )?;
            Ok(drive_to(
                config,
                nav_loop,
                &shared,
                clock.as_ref(),
                (device_dir, map_out),
                goal,
            ))
        })
        .map(|(mut report, mut watch)| {
            if base && report.reached {
                let beacon = match run_beacon_phase(config, &shared, beacon_line, clock.as_ref()) {
                    Ok((mut beacon, pan_rad)) => {
                        beacon.ball_distance_m = watch
                            .read()
                            .and_then(|truth| camera_to_ball_m(config, &truth, pan_rad));
                        beacon
                    }
                    Err(err) => BeaconReport {
                        done: false,
                        reason: Some(format!("{err:#}")),
                        ball_distance_m: None,
                        sightings: 0,
                    },
                };
                if !beacon.done {
                    report.reached = false;
                    report.reason = Some(format!(
                        "the beacon was not reached: {}",
                        beacon.reason.as_deref().unwrap_or("unknown")
                    ));
                }
                report.beacon = Some(beacon);
            }
            (report, watch)
        });
    shared.failsafe().halt();
    clock.sleep_until(clock.now() + STOP_SETTLE);
    done.store(true, Ordering::Release);
    shared.shut_down();
    let _ = loops.join();
    if !shared.failsafe().retry_stop() {
        shared.failsafe().stop_now();
    }
    let (mut report, watch) = result?;
    let mut watch = watch;
    watch.read();
    report.truth = watch.pose().map(Into::into);
    report.collisions = watch.collisions();
    if watch.closest_m.is_some() {
        report.closest_approach_m = watch.closest_m;
        report.closest_approach_from = "truth";
    }
    report.believed = shared.status().pose.into();
    report.stop_sent = shared.failsafe().stop_record().is_sent();
    Ok(report)
}

/// Hands the goal to the loop and watches until it is reached, given up, the
/// failsafe fires or the time limit passes.
fn drive_to(
    config: &Config,
    mut nav_loop: NavLoop,
    shared: &Shared,
    clock: &dyn Clock,
    (device_dir, map_out): (Option<&Path>, Option<&Path>),
    goal: Point,
) -> (NavigateReport, TruthWatch) {
    let mut watch = TruthWatch::new(device_dir);
    let limit = clock.now() + time_limit(&config.nav, Point::default(), &[goal]);
    let id = nav_loop.goto(goal);
    let reason = loop {
        clock.sleep_until(clock.now() + WATCH_PERIOD);
        watch.read();
        let status = nav_loop.status();
        if let Some(reason) = shared.failsafe().reason() {
            break Some(format!("stopped by the failsafe: {reason}"));
        }
        if status.phase_goal_id == id {
            match &status.phase {
                NavPhase::Arrived => break None,
                NavPhase::Failed(failure) => break Some(failure.to_string()),
                _ => {}
            }
        }
        if clock.now() > limit {
            break Some(format!(
                "time limit reached {:.0} m from the goal",
                shared.state().pose.position().distance_to(goal)
            ));
        }
    };
    nav_loop.stop();
    let status = nav_loop.status();
    if let (Some(path), Some(navigator)) = (map_out, nav_loop.finish()) {
        match save_map(navigator.map(), path) {
            Ok(()) => tracing::info!(path = %path.display(), "obstacle map saved"),
            Err(err) => tracing::warn!(%err, "the obstacle map was not saved"),
        }
    }
    let report = NavigateReport {
        reached: reason.is_none(),
        reason,
        believed: shared.status().pose.into(),
        truth: None,
        replans: status.replans,
        replans_at: status.replan_poses.iter().map(|p| [p.x, p.y]).collect(),
        plans: status.plans,
        closest_approach_m: status.closest_map_m,
        closest_approach_from: "map",
        collisions: None,
        cycles: status.cycles,
        frames_dropped: status.frames_dropped,
        loop_hz: if status.mean_period_s > 0.0 {
            1.0 / status.mean_period_s
        } else {
            0.0
        },
        perceive_ms: [status.perceive_ms.0, status.perceive_ms.1],
        plan_ms: [status.plan_ms.0, status.plan_ms.1],
        stop_sent: false,
        beacon: None,
    };
    (report, watch)
}

/// The last line of a `navigate` that failed before driving: the report's
/// `reached` false and why.
pub fn failure_line(error: &str) -> String {
    serde_json::json!({ "reached": false, "reason": error, "believed": null, "truth": null })
        .to_string()
}

/// Parses `"x,y"` (metres, start frame), bounded like a drive's waypoints.
pub fn parse_goal(text: &str) -> anyhow::Result<Point> {
    let points =
        super::drive::parse_waypoints(text).map_err(|e| anyhow::anyhow!("--goal {text:?}: {e}"))?;
    match points.as_slice() {
        [goal] => Ok(*goal),
        _ => anyhow::bail!("--goal {text:?}: expected one \"x,y\" pair in metres"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_goal_is_one_bounded_pair() {
        assert_eq!(parse_goal("3.5,-0.25").unwrap(), Point::new(3.5, -0.25));
        for bad in ["", "1,2 3,4", "1;2", "nan,0", "1e9,0"] {
            let err = parse_goal(bad).expect_err(bad).to_string();
            assert!(err.contains("--goal"), "{bad}: {err}");
        }
    }
}

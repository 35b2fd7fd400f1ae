//! `rover-fw drive`: drive a given path with the onboard stack, independent of which
//! hardware (real drivers or fakes) sits behind the traits.

use std::sync::Arc;
use std::time::Duration;

use serde::Serialize;

use super::ackermann::WHEEL_COUNT;
use super::clock::Clock;
use super::config::NavConfig;
use super::goal::{GoalMode, Plan};
use super::hardware::{DriveActuator, HardwareError, ImuSource, WheelOdometry};
use super::heading::wrap_angle;
use super::pose::{Point, Pose};
use super::shared::{NavStatus, Shared};
use super::stack::NavStack;

/// Why a path could not be driven at all.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriveError {
    /// The `--waypoints` text is malformed.
    #[error(
        "invalid waypoint {index} {text:?}: expected \"x,y\" in metres, e.g. --waypoints \"2,0 2,2\""
    )]
    BadWaypoint {
        /// 1-based position in the list.
        index: usize,
        /// The offending item.
        text: String,
    },
    /// A waypoint is implausibly far for dead reckoning.
    #[error(
        "waypoint {index} is {distance_m:.0} m from the start; dead reckoning paths are limited to {MAX_WAYPOINT_DISTANCE_M} m"
    )]
    TooFar {
        /// 1-based position in the list.
        index: usize,
        /// Its distance from the start, metres.
        distance_m: f64,
    },
    /// No waypoints were given.
    #[error("no waypoints given: pass --waypoints \"x1,y1 x2,y2 ...\"")]
    NoWaypoints,
    /// The IMU failed during the standstill gyro-bias calibration.
    #[error("gyro bias calibration failed: {0}")]
    Calibration(HardwareError),
}

/// How long localisation keeps running after the wheels were stopped at the
/// end of a drive, before the final pose is taken: the stop needs the servo line
/// (about 60 ms for ten servos at 9600 baud) and the servos' slew (about 70 ms
/// from cruise), and the counters see the wheels run down only after that.
pub const STOP_SETTLE: Duration = Duration::from_millis(400);

/// Farthest a waypoint may be from the start, metres: far beyond what dead
/// reckoning can reach with useful accuracy, and it keeps time limits finite.
pub const MAX_WAYPOINT_DISTANCE_M: f64 = 1000.0;

/// Parses `"x1,y1 x2,y2 ..."` (metres, start frame).
pub fn parse_waypoints(text: &str) -> Result<Vec<Point>, DriveError> {
    let points = text
        .split_whitespace()
        .enumerate()
        .map(|(i, item)| {
            let bad = || DriveError::BadWaypoint {
                index: i + 1,
                text: item.to_owned(),
            };
            let (x, y) = item.split_once(',').ok_or_else(bad)?;
            let x: f64 = x.trim().parse().map_err(|_| bad())?;
            let y: f64 = y.trim().parse().map_err(|_| bad())?;
            if x.is_finite() && y.is_finite() {
                Ok(Point::new(x, y))
            } else {
                Err(bad())
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let Some((index, point)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| p.distance_to(Point::default()) > MAX_WAYPOINT_DISTANCE_M)
    {
        let distance_m = point.distance_to(Point::default());
        return Err(DriveError::TooFar {
            index: index + 1,
            distance_m,
        });
    }
    if points.is_empty() {
        Err(DriveError::NoWaypoints)
    } else {
        Ok(points)
    }
}

/// Time allowed for a path: three times its length at cruise speed (turns and
/// loops around unreachable points), plus a minute.
pub fn time_limit(config: &NavConfig, start: Point, goals: &[Point]) -> Duration {
    let mut length = 0.0;
    let mut from = start;
    for &goal in goals {
        length += from.distance_to(goal);
        from = goal;
    }
    Duration::from_secs_f64(3.0 * length / config.goal.cruise_speed_mps + 60.0)
}

/// Measures the gyro yaw-rate bias (IMU axes) at standstill: the mean rate over
/// `config.heading.bias_calibration_s`, sampled at the localisation rate.
pub fn calibrate_gyro_bias<I: ImuSource>(
    imu: &mut I,
    clock: &dyn Clock,
    config: &NavConfig,
) -> Result<f64, DriveError> {
    let period = Duration::from_secs_f64(1.0 / config.localisation_hz);
    let samples = (config.heading.bias_calibration_s * config.localisation_hz).round() as u32;
    let mut sum = 0.0;
    let mut due = clock.now();
    for _ in 0..samples {
        clock.sleep_until(due);
        sum += imu.read().map_err(DriveError::Calibration)?.yaw_rate_rps;
        due += period;
    }
    Ok(if samples == 0 {
        config.heading.gyro_bias_rps
    } else {
        sum / f64::from(samples)
    })
}

/// How the loops are run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunMode {
    /// One thread per loop on a real clock (the rover).
    Threads,
    /// All loops on the calling thread in time order (deterministic on a
    /// simulated clock).
    Lockstep,
}

/// How a drive ended.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveOutcome {
    /// Every waypoint was reached.
    pub reached: bool,
    /// Why not, when not.
    pub failure: Option<String>,
    /// Final believed pose.
    pub believed: Pose,
    /// Final status snapshot, with the loops' timing.
    pub status: NavStatus,
    /// The measured gyro bias, rad/s, IMU axes.
    pub gyro_bias_rps: f64,
}

/// Drives through `goals` from the origin, stopping the wheels at the end.
pub fn drive_path<I, O, A>(
    config: &NavConfig,
    mut imu: I,
    odometry: O,
    actuator: A,
    goals: &[Point],
    clock: Arc<dyn Clock>,
    mode: RunMode,
) -> Result<DriveOutcome, DriveError>
where
    I: ImuSource + 'static,
    O: WheelOdometry + 'static,
    A: DriveActuator + 'static,
{
    let mut config = config.clone();
    if config.heading.bias_calibration_s > 0.0 {
        config.heading.gyro_bias_rps = calibrate_gyro_bias(&mut imu, clock.as_ref(), &config)?;
        tracing::info!(
            bias_rps = config.heading.gyro_bias_rps,
            "gyro bias measured at standstill"
        );
    }
    let start = Pose::default();
    let limit = clock.now() + time_limit(&config, start.position(), goals);
    let stack = NavStack::new(&config, start, imu, odometry, actuator);
    let plan = Plan::through(
        start.position(),
        goals,
        config.goal.waypoint_spacing_m,
        config.goal.cruise_speed_mps,
    );
    stack.shared.publish_plan(plan);
    let shared = Arc::clone(&stack.shared);
    let done = |shared: &Shared, now: Duration| {
        now > limit || shared.state().mode == GoalMode::Arrived || shared.failsafe().is_triggered()
    };
    // The end of the path, a timeout or a failure: in every case the wheels stop
    // first, and the loops run on for STOP_SETTLE so that localisation counts
    // what the wheels still roll; only then are the poses taken.
    let mut halted_at = None;
    let finished = move |shared: &Shared, now: Duration| match halted_at {
        None => {
            if done(shared, now) {
                shared.failsafe().halt();
                halted_at = Some(now);
            }
            false
        }
        Some(at) => now >= at + STOP_SETTLE,
    };
    match mode {
        RunMode::Threads => {
            let mut finished = finished;
            let stop_clock = Arc::clone(&clock);
            stack.loops.run_threaded(
                clock,
                Arc::clone(&shared),
                Duration::from_millis(20),
                move |s| finished(s, stop_clock.now()),
            );
        }
        RunMode::Lockstep => {
            let mut loops = stack.loops;
            loops.run_lockstep(clock.as_ref(), &shared, finished);
        }
    }
    shared.failsafe().stop_now();
    let status = shared.status();
    let reached = status.mode == GoalMode::Arrived && status.failsafe.is_none();
    let failure = (!reached).then(|| failure_reason(&status, &shared));
    Ok(DriveOutcome {
        reached,
        failure,
        believed: status.pose,
        status,
        gyro_bias_rps: config.heading.gyro_bias_rps,
    })
}

fn failure_reason(status: &NavStatus, shared: &Shared) -> String {
    if let Some(reason) = &status.failsafe {
        return format!("stopped by the failsafe: {reason}");
    }
    let target = shared.state().target.map(|w| w.point);
    format!(
        "time limit reached with {} of {} waypoints done; driving to {:?}",
        status.reached_required, status.required_total, target
    )
}

/// A pose as reported on the last line of `rover-fw drive`, heading wrapped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReportPose {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Radians in (-pi, pi].
    pub heading: f64,
}

impl From<Pose> for ReportPose {
    fn from(pose: Pose) -> Self {
        Self {
            x: pose.x,
            y: pose.y,
            heading: wrap_angle(pose.heading),
        }
    }
}

/// The last line `rover-fw drive` prints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DriveReport {
    /// The path was completed.
    pub reached: bool,
    /// Where the rover believes it is.
    pub believed: ReportPose,
    /// Where the simulator says it is (`null` without a simulator), in the same
    /// frame as `believed`: from where the rover started, x along its start heading.
    pub truth: Option<ReportPose>,
    /// Wheels dead reckoning was leaving out at the end (their encoders
    /// disagreed with the others), order FL ML RL FR MR RR.
    pub excluded_wheels: [bool; WHEEL_COUNT],
    /// Localisation steps each wheel was left out over the drive, same order.
    pub exclusion_counts: [u64; WHEEL_COUNT],
}

impl DriveReport {
    /// The report of a finished drive; `truth` is the simulator's pose, in the
    /// start frame like the believed one.
    pub fn new(outcome: &DriveOutcome, truth: Option<Pose>) -> Self {
        Self {
            reached: outcome.reached,
            believed: outcome.believed.into(),
            truth: truth.map(Into::into),
            excluded_wheels: outcome.status.excluded_wheels,
            exclusion_counts: outcome.status.exclusion_counts,
        }
    }
}

/// The last line of a `rover-fw drive` that failed before driving (a bad
/// argument or config, a device that would not open, a failed calibration): the
/// [`DriveReport`] fields with `reached` false and no poses, plus why.
pub fn failure_line(error: &str) -> String {
    /// [`DriveReport`]'s fields in its order, then the error.
    #[derive(Serialize)]
    struct FailureReport<'a> {
        reached: bool,
        believed: Option<ReportPose>,
        truth: Option<ReportPose>,
        excluded_wheels: Option<[bool; WHEEL_COUNT]>,
        exclusion_counts: Option<[u64; WHEEL_COUNT]>,
        error: &'a str,
    }
    let report = FailureReport {
        reached: false,
        believed: None,
        truth: None,
        excluded_wheels: None,
        exclusion_counts: None,
        error,
    };
    // Plain fields and a string always serialise; the fallback keeps the
    // contract even so.
    serde_json::to_string(&report).unwrap_or_else(|_| {
        r#"{"reached":false,"believed":null,"truth":null,"excluded_wheels":null,"exclusion_counts":null,"error":"unprintable error"}"#.to_owned()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drive_that_cannot_start_reports_the_same_fields_with_no_poses_and_the_error() {
        let line = failure_line("cannot prepare the 3dm-gx1 imu at gx1: timed out");
        let json: serde_json::Value = serde_json::from_str(&line).expect("one json object");
        assert_eq!(json["reached"], serde_json::Value::Bool(false));
        assert!(json["believed"].is_null() && json["truth"].is_null());
        assert_eq!(
            json["error"].as_str(),
            Some("cannot prepare the 3dm-gx1 imu at gx1: timed out")
        );
        assert!(!line.contains('\n'));
        assert!(line.starts_with(r#"{"reached":false,"believed":null,"truth":null,"#));
        // Every field of a completed drive's report is there, plus the error.
        let report = DriveReport {
            reached: true,
            believed: Pose::default().into(),
            truth: None,
            excluded_wheels: [false; WHEEL_COUNT],
            exclusion_counts: [0; WHEEL_COUNT],
        };
        let success = serde_json::to_value(report).expect("json");
        let keys = |v: &serde_json::Value| {
            v.as_object()
                .map(|o| o.keys().cloned().collect::<Vec<_>>())
                .unwrap_or_default()
        };
        let mut expected = keys(&success);
        expected.push("error".to_owned());
        expected.sort();
        assert_eq!(keys(&json), expected);
    }

    #[test]
    fn waypoints_parse_from_space_separated_pairs() {
        let points = parse_waypoints(" 2,0  2,2 -1.5,0.25 ").expect("valid");
        assert_eq!(
            points,
            vec![
                Point::new(2.0, 0.0),
                Point::new(2.0, 2.0),
                Point::new(-1.5, 0.25)
            ]
        );
    }

    #[test]
    fn a_malformed_waypoint_is_named_in_the_error() {
        let err = parse_waypoints("2,0 2;2").expect_err("bad");
        assert!(err.to_string().contains("waypoint 2 \"2;2\""), "{err}");
        assert!(parse_waypoints("1,nan").is_err());
        let far = parse_waypoints("1,0 1e300,0").expect_err("too far");
        assert!(far.to_string().contains("waypoint 2"), "{far}");
        assert!(matches!(
            parse_waypoints("  "),
            Err(DriveError::NoWaypoints)
        ));
    }

    #[test]
    fn the_report_serialises_with_a_null_truth_and_a_wrapped_heading() {
        let believed = Pose {
            x: 1.0,
            y: 2.0,
            heading: 2.0 * std::f64::consts::PI + 0.5,
        };
        let report = DriveReport {
            reached: true,
            believed: believed.into(),
            truth: None,
            excluded_wheels: [false; WHEEL_COUNT],
            exclusion_counts: [0; WHEEL_COUNT],
        };
        let json = serde_json::to_value(report).expect("json");
        assert_eq!(json["truth"], serde_json::Value::Null);
        assert!((json["believed"]["heading"].as_f64().unwrap_or(0.0) - 0.5).abs() < 1e-9);
        assert_eq!(json["reached"], serde_json::Value::Bool(true));
    }
}

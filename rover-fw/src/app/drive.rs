//! `rover-fw drive`: the waypoint list it is given and the JSON report it prints
//! last. The drive itself is [`crate::runtime::drive_path`]; on the real devices,
//! [`super::drive_command`].

use serde::Serialize;

use crate::nav::ackermann::WHEEL_COUNT;
use crate::nav::heading::wrap_angle;
use crate::nav::pose::{Point, Pose};
use crate::runtime::drive_path::DriveOutcome;

/// A waypoint list that cannot be driven.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum WaypointError {
    /// An item of the list is not an `x,y` pair of finite numbers.
    #[error("invalid waypoint {index} {text:?}: expected \"x,y\" in metres")]
    Malformed {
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
    /// The whole path is longer than a drive may be.
    #[error(
        "the path through the waypoints is {length_km:.0} km long; a drive is limited to {} km",
        MAX_PATH_LENGTH_M / 1000.0
    )]
    TooLong {
        /// Its length from the start through every waypoint, km.
        length_km: f64,
    },
    /// The list is empty.
    #[error("no waypoints given")]
    Empty,
}

/// Farthest a waypoint may be from the start, metres: far beyond what dead
/// reckoning can reach with useful accuracy, and it keeps time limits finite.
pub const MAX_WAYPOINT_DISTANCE_M: f64 = 1000.0;

/// Longest path from the start through every waypoint, metres. The plan holds a
/// point every `nav.goal.waypoint_spacing_m`: at the finest spacing allowed,
/// 10 km is half a million points (16 MB), and a list of many far waypoints
/// cannot make it more.
pub const MAX_PATH_LENGTH_M: f64 = 10_000.0;

/// Parses `"x1,y1 x2,y2 ..."` (metres, start frame).
pub fn parse_waypoints(text: &str) -> Result<Vec<Point>, WaypointError> {
    let points = text
        .split_whitespace()
        .enumerate()
        .map(|(i, item)| {
            let bad = || WaypointError::Malformed {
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
        return Err(WaypointError::TooFar {
            index: index + 1,
            distance_m,
        });
    }
    let length_m: f64 = std::iter::once(Point::default())
        .chain(points.iter().copied())
        .zip(&points)
        .map(|(from, &to)| from.distance_to(to))
        .sum();
    if length_m > MAX_PATH_LENGTH_M {
        return Err(WaypointError::TooLong {
            length_km: length_m / 1000.0,
        });
    }
    if points.is_empty() {
        Err(WaypointError::Empty)
    } else {
        Ok(points)
    }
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
    /// Whether the last stop reached the servo boards. False means the boards may
    /// still hold driving targets: the rover may be moving.
    pub stop_sent: bool,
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
            stop_sent: outcome.status.stop.is_sent(),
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
        stop_sent: Option<bool>,
        error: &'a str,
    }
    let report = FailureReport {
        reached: false,
        believed: None,
        truth: None,
        excluded_wheels: None,
        exclusion_counts: None,
        stop_sent: None,
        error,
    };
    // Plain fields and a string always serialise; the fallback keeps the
    // contract even so.
    serde_json::to_string(&report).unwrap_or_else(|_| {
        r#"{"reached":false,"believed":null,"truth":null,"excluded_wheels":null,"exclusion_counts":null,"stop_sent":null,"error":"unprintable error"}"#.to_owned()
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
            stop_sent: true,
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
        assert!(matches!(parse_waypoints("  "), Err(WaypointError::Empty)));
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
            stop_sent: true,
        };
        let json = serde_json::to_value(report).expect("json");
        assert_eq!(json["truth"], serde_json::Value::Null);
        assert!((json["believed"]["heading"].as_f64().unwrap_or(0.0) - 0.5).abs() < 1e-9);
        assert_eq!(json["reached"], serde_json::Value::Bool(true));
    }

    #[test]
    fn a_path_longer_than_any_drive_is_refused() {
        // Every waypoint is within reach of the start, but back and forth over
        // 2 km twenty times is 79 km of plan to fill in.
        let text = "1000,0 -1000,0 ".repeat(20);
        let err = parse_waypoints(&text).expect_err("too long").to_string();
        assert!(err.contains("79 km") && err.contains("10 km"), "{err}");
        assert!(parse_waypoints(&"1000,0 -1000,0 ".repeat(2)).is_ok());
    }
}

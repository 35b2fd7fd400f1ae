//! `rover-fw path`: plan one path on a map file and print it, so a map made by hand
//! (or saved by the rover) can be checked without a rover.
//!
//! The map is read in the ROS `map_server` format ([`crate::perception::map_file`]);
//! the whole known part of it is the planning window, with the safety margin of
//! `--margin-cells` (default the map default, 4 cells). The planner is
//! [`crate::path::plan`] with its default settings and the given time budget.

use std::fmt;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use crate::nav::{Point, Pose};
use crate::path::{
    PlanError, PlanGrid, PlanGridError, PlanRequest, PlannedPath, PlannerConfig, monotonic_clock,
    plan,
};
use crate::perception::map_file::{MapFileError, MapFileLimits, load_map};
use crate::perception::{GridMap, MapConfig, MapError};

/// Largest coordinate accepted for a start or goal, metres (the map file's origin
/// bound).
pub const MAX_COORD_M: f64 = 1e6;

/// Largest time budget accepted, milliseconds.
pub const MAX_TIME_LIMIT_MS: u64 = 60_000;

/// Time budget when none is given, milliseconds.
pub const DEFAULT_TIME_LIMIT_MS: u64 = 1_000;

/// One planning question as the command line gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct PathQuery {
    /// The map's YAML file.
    pub map: PathBuf,
    /// Where the rover is and which way it faces.
    pub start: Pose,
    /// Where it should go.
    pub goal: Point,
    /// Safety margin around obstacles, cells; `None` keeps the map default.
    pub margin_cells: Option<u32>,
    /// Search budget, milliseconds.
    pub time_limit_ms: u64,
}

/// Why a path command failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum PathCommandError {
    /// `--start` is not `x,y,heading` with finite, bounded numbers.
    Start(NumberListError),
    /// `--goal` is not `x,y` with finite, bounded numbers.
    Goal(NumberListError),
    /// `--margin-cells` is out of range.
    Margin(MapError),
    /// `--time-limit-ms` is out of range.
    TimeLimit(u64),
    /// The map file could not be loaded.
    Map(MapFileError),
    /// The map holds no known cell.
    EmptyMap(PathBuf),
    /// The map is too large to plan on as one window.
    Grid(PlanGridError),
    /// A point is outside the map.
    Outside {
        /// "start" or "goal".
        what: &'static str,
        /// The point.
        point: Point,
        /// Lower-left corner of the map, metres.
        lo: Point,
        /// Upper-right corner of the map, metres.
        hi: Point,
    },
    /// The planner found no path or refused the question.
    Plan(PlanError),
}

impl fmt::Display for PathCommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Start(why) => write!(
                f,
                "--start {why}: expected x,y,heading (metres, metres, degrees CCW from +x), e.g. --start 0.5,0.5,90"
            ),
            Self::Goal(why) => {
                write!(f, "--goal {why}: expected x,y in metres, e.g. --goal 3,2")
            }
            Self::Margin(e) => write!(f, "--margin-cells: {e}"),
            Self::TimeLimit(ms) => {
                write!(f, "--time-limit-ms {ms} is outside 1..={MAX_TIME_LIMIT_MS}")
            }
            Self::Map(e) => write!(f, "cannot load the map: {e}"),
            Self::EmptyMap(path) => write!(
                f,
                "map {} has no known cell: nothing to plan on",
                path.display()
            ),
            Self::Grid(e) => write!(f, "cannot plan on the map: {e}"),
            Self::Outside {
                what,
                point,
                lo,
                hi,
            } => write!(
                f,
                "the {what} ({}, {}) is outside the map, which covers x {}..{} and y {}..{} m",
                point.x, point.y, lo.x, hi.x, lo.y, hi.y
            ),
            Self::Plan(e) => write!(f, "no path: {e}"),
        }
    }
}

impl std::error::Error for PathCommandError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Margin(e) => Some(e),
            Self::Map(e) => Some(e),
            Self::Grid(e) => Some(e),
            Self::Plan(e) => Some(e),
            _ => None,
        }
    }
}

/// Why a list of comma-separated numbers (a point or a pose) was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NumberListError {
    /// It has the wrong number of values.
    #[error("{text:?} has {found} values, not {expected}")]
    Count {
        /// The list as given.
        text: String,
        /// Values found in it.
        found: usize,
        /// Values it must have.
        expected: usize,
    },
    /// A value does not parse as a number.
    #[error("{0:?} is not a number")]
    NotANumber(String),
    /// A value is infinite or NaN.
    #[error("{0:?} is not a finite number")]
    NotFinite(String),
    /// A value is larger than any map holds.
    #[error("{value:?} is beyond +-{bound}")]
    Beyond {
        /// The value as given.
        value: String,
        /// The largest magnitude allowed.
        bound: f64,
    },
    /// A heading is more than a full turn either way, degrees.
    #[error("heading {0} is beyond +-360 degrees")]
    Heading(f64),
}

/// Parses `n` comma-separated numbers, each finite and within `bound`.
fn numbers(text: &str, n: usize, bound: f64) -> Result<Vec<f64>, NumberListError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != n {
        return Err(NumberListError::Count {
            text: text.to_string(),
            found: parts.len(),
            expected: n,
        });
    }
    parts
        .iter()
        .map(|p| {
            let v: f64 = p
                .parse()
                .map_err(|_| NumberListError::NotANumber(p.to_string()))?;
            if !v.is_finite() {
                Err(NumberListError::NotFinite(p.to_string()))
            } else if v.abs() > bound {
                Err(NumberListError::Beyond {
                    value: p.to_string(),
                    bound,
                })
            } else {
                Ok(v)
            }
        })
        .collect()
}

/// Parses `x,y,heading`: metres, metres, degrees counter-clockwise from +x.
pub fn parse_start(text: &str) -> Result<Pose, PathCommandError> {
    let v = numbers(text, 3, MAX_COORD_M).map_err(PathCommandError::Start)?;
    if v[2].abs() > 360.0 {
        return Err(PathCommandError::Start(NumberListError::Heading(v[2])));
    }
    Ok(Pose {
        x: v[0],
        y: v[1],
        heading: v[2].to_radians(),
    })
}

/// Parses `x,y` in metres.
pub fn parse_goal(text: &str) -> Result<Point, PathCommandError> {
    let v = numbers(text, 2, MAX_COORD_M).map_err(PathCommandError::Goal)?;
    Ok(Point::new(v[0], v[1]))
}

/// Loads the map, checking the margin first so a bad flag is named before the
/// file is read.
fn load(query: &PathQuery) -> Result<GridMap, PathCommandError> {
    let defaults = MapConfig::default();
    let config = MapConfig {
        margin_cells: query.margin_cells.unwrap_or(defaults.margin_cells),
        ..defaults
    };
    config.validate().map_err(PathCommandError::Margin)?;
    load_map(&query.map, config, &MapFileLimits::default()).map_err(PathCommandError::Map)
}

/// Refuses a point outside the grid with the map's extent in the message.
fn inside(grid: &PlanGrid, what: &'static str, point: Point) -> Result<(), PathCommandError> {
    if grid.cell_of(point).is_some() {
        return Ok(());
    }
    let lo = grid.origin();
    let hi = Point::new(
        lo.x + grid.width() as f64 * grid.resolution_m(),
        lo.y + grid.height() as f64 * grid.resolution_m(),
    );
    Err(PathCommandError::Outside {
        what,
        point,
        lo,
        hi,
    })
}

/// Plans `query` on its map with the planner's default settings, reading time from
/// `now`.
pub fn plan_on_map(
    query: &PathQuery,
    now: &dyn Fn() -> Duration,
) -> Result<PlannedPath, PathCommandError> {
    if !(1..=MAX_TIME_LIMIT_MS).contains(&query.time_limit_ms) {
        return Err(PathCommandError::TimeLimit(query.time_limit_ms));
    }
    let map = load(query)?;
    let (lo, (width, height)) = map
        .known_bounds()
        .ok_or_else(|| PathCommandError::EmptyMap(query.map.clone()))?;
    let grid = PlanGrid::from_map(&map, lo, width, height).map_err(PathCommandError::Grid)?;
    inside(&grid, "start", query.start.position())?;
    inside(&grid, "goal", query.goal)?;
    let request = PlanRequest {
        start: query.start,
        goal: query.goal,
        budget: Duration::from_millis(query.time_limit_ms),
    };
    plan(&grid, &request, &PlannerConfig::default(), now).map_err(PathCommandError::Plan)
}

/// The flags of `rover-fw path`.
#[derive(Debug, clap::Args)]
pub struct PathArgs {
    /// The map's YAML file (ROS map_server format, naming a PGM beside it).
    #[arg(long)]
    map: PathBuf,
    /// Start pose "x,y,heading": metres, metres, degrees counter-clockwise from +x.
    #[arg(long, allow_hyphen_values = true)]
    start: String,
    /// Goal "x,y" in metres.
    #[arg(long, allow_hyphen_values = true)]
    goal: String,
    /// Safety margin around obstacles, cells (0..=64; default 4).
    #[arg(long)]
    margin_cells: Option<u32>,
    /// Search budget, milliseconds (1..=60000); then the best partial path is
    /// printed, marked partial.
    #[arg(long, default_value_t = DEFAULT_TIME_LIMIT_MS)]
    time_limit_ms: u64,
    /// Print the path as one JSON object (waypoints, length_m, partial,
    /// closest_approach_m, elapsed_ms) instead of a summary line.
    #[arg(long)]
    json: bool,
}

impl PathArgs {
    /// The planning question the flags ask.
    pub fn query(&self) -> Result<PathQuery, PathCommandError> {
        Ok(PathQuery {
            map: self.map.clone(),
            start: parse_start(&self.start)?,
            goal: parse_goal(&self.goal)?,
            margin_cells: self.margin_cells,
            time_limit_ms: self.time_limit_ms,
        })
    }
}

/// Runs the command: the planned path as one line of JSON.
pub fn run_path(query: &PathQuery) -> Result<String, PathCommandError> {
    let clock = monotonic_clock();
    let path = plan_on_map(query, &clock)?;
    // Plain numbers, vectors and options always serialise.
    Ok(serde_json::to_string(&path).expect("a planned path always serialises"))
}

/// One line for a person reading the terminal.
fn summary_line(path: &PlannedPath) -> String {
    let clearance = path
        .closest_approach_m
        .map_or_else(|| "no obstacle".to_owned(), |c| format!("{c:.2} m"));
    format!(
        "{} waypoints, {:.2} m{}, closest approach {clearance}, planned in {:.1} ms",
        path.waypoints.len(),
        path.length_m,
        if path.partial { " (partial)" } else { "" },
        path.elapsed_ms
    )
}

/// `rover-fw path`: prints the path (JSON with `--json`), or one error line on
/// stderr with a failing exit status.
pub fn main(args: &PathArgs) -> anyhow::Result<ExitCode> {
    let outcome = args.query().and_then(|query| {
        let clock = monotonic_clock();
        plan_on_map(&query, &clock)
    });
    match outcome {
        Ok(path) if args.json => println!("{}", serde_json::to_string(&path)?),
        Ok(path) => println!("{}", summary_line(&path)),
        Err(err) => {
            eprintln!("rover-fw path: {err}");
            return Ok(ExitCode::FAILURE);
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::CellIndex;
    use crate::perception::map_file::encode_pgm;

    const RES: f64 = 0.05;
    /// The room: 6 m x 4 m.
    const W: usize = 120;
    const H: usize = 80;

    /// A ROS `map_saver` style YAML, as ROS writes it.
    const ROS_YAML: &str = "image: room.pgm\nresolution: 0.050000\norigin: [0.000000, 0.000000, 0.000000]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n\n";

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("path-cmd-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Whether the room's cell (x, y) (y up) is a wall: the border, and a wall at
    /// x = 3.0..3.1 m from the floor up to y = 2.0 m. The corner x >= 5.5 m,
    /// y >= 3.5 m is unknown (grey).
    fn room_pixel(x: usize, y: usize) -> u8 {
        let wall =
            x == 0 || y == 0 || x == W - 1 || y == H - 1 || ((60..62).contains(&x) && y < 40);
        if wall {
            0
        } else if x >= 110 && y >= 70 {
            205
        } else {
            254
        }
    }

    /// Writes the room as `room.yaml` + `room.pgm` in a fresh folder.
    fn room_map(name: &str) -> PathBuf {
        let dir = temp_dir(name);
        let mut pixels = Vec::with_capacity(W * H);
        for row in 0..H {
            // The image's top row is the highest y.
            let y = H - 1 - row;
            pixels.extend((0..W).map(|x| room_pixel(x, y)));
        }
        std::fs::write(dir.join("room.pgm"), encode_pgm(W, H, &pixels)).unwrap();
        std::fs::write(dir.join("room.yaml"), ROS_YAML).unwrap();
        dir.join("room.yaml")
    }

    fn query(map: PathBuf, start: &str, goal: &str) -> PathQuery {
        PathQuery {
            map,
            start: parse_start(start).unwrap(),
            goal: parse_goal(goal).unwrap(),
            margin_cells: None,
            time_limit_ms: DEFAULT_TIME_LIMIT_MS,
        }
    }

    /// A clock that never moves: the budget never runs out.
    fn frozen() -> Duration {
        Duration::ZERO
    }

    #[test]
    fn a_ros_style_map_loads_with_walls_free_cells_and_unknowns() {
        let yaml = room_map("ros");
        let map = load(&query(yaml.clone(), "1.5,1.5,0", "4.5,1.5")).unwrap();
        std::fs::remove_dir_all(yaml.parent().unwrap()).unwrap();
        assert_eq!(map.resolution_m(), RES);
        assert_eq!(map.probability(CellIndex::new(60, 10)), Some(1.0));
        assert_eq!(map.probability(CellIndex::new(10, 10)), Some(0.0));
        assert_eq!(map.probability(CellIndex::new(115, 75)), None);
        assert_eq!(map.known_bounds(), Some((CellIndex::new(0, 0), (W, H))));
    }

    #[test]
    fn the_path_goes_round_the_wall_over_free_cells_to_the_goal() {
        let yaml = room_map("round");
        let q = query(yaml.clone(), "1.5,1.5,0", "4.5,1.5");
        let path = plan_on_map(&q, &frozen).unwrap();
        let map = load(&q).unwrap();
        std::fs::remove_dir_all(yaml.parent().unwrap()).unwrap();
        assert!(!path.partial);
        let last = path.waypoints.last().unwrap();
        assert!((last.x - 4.5).abs() < 1e-6 && (last.y - 1.5).abs() < 1e-6);
        // Round the wall's top end (2.0 m) plus the 20 cm margin.
        assert!(path.waypoints.iter().any(|w| w.y > 2.2), "{path:?}");
        for w in &path.waypoints {
            let cell = map.cell_of(Point::new(w.x, w.y)).unwrap();
            assert_eq!(map.probability(cell), Some(0.0), "waypoint {w:?}");
        }
        // At least up over the wall's end and down again: 2 x hypot(1.5, 0.7).
        assert!(
            path.length_m > 3.3 && path.length_m < 8.0,
            "{}",
            path.length_m
        );
        let clearance = path.closest_approach_m.unwrap();
        assert!(clearance >= 0.2, "{clearance}");
    }

    #[test]
    fn the_command_prints_one_json_object_with_the_path_fields() {
        let yaml = room_map("json");
        let out = run_path(&query(yaml.clone(), "1.5,1.5,0", "2.5,1.5"));
        std::fs::remove_dir_all(yaml.parent().unwrap()).unwrap();
        let out = out.unwrap();
        assert!(!out.contains('\n'));
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        for key in ["length_m", "partial", "closest_approach_m", "elapsed_ms"] {
            assert!(v.get(key).is_some(), "{key} missing from {out}");
        }
        let first = &v["waypoints"][0];
        for key in ["x", "y", "speed_mps"] {
            assert!(first[key].is_f64(), "{key} missing from {first}");
        }
        assert!(
            (v["length_m"].as_f64().unwrap() - 1.0).abs() < 0.05,
            "{out}"
        );
    }

    #[test]
    fn a_wider_margin_closes_a_gap_the_default_one_passes() {
        let yaml = room_map("margin");
        let mut q = query(yaml.clone(), "1.5,1.5,0", "4.5,1.5");
        let open = plan_on_map(&q, &frozen);
        // The gap above the wall is 1.95 m: a 20-cell margin each side closes it.
        q.margin_cells = Some(20);
        let closed = plan_on_map(&q, &frozen);
        std::fs::remove_dir_all(yaml.parent().unwrap()).unwrap();
        assert!(!open.unwrap().partial);
        assert!(
            matches!(
                closed,
                Err(PathCommandError::Plan(PlanError::NoPath { .. }))
            ),
            "{closed:?}"
        );
    }

    #[test]
    fn a_start_on_a_wall_or_off_the_map_is_one_clear_error() {
        let yaml = room_map("blocked");
        let on_wall = plan_on_map(&query(yaml.clone(), "3.05,1.0,0", "4.5,1.5"), &frozen);
        let near_wall = plan_on_map(&query(yaml.clone(), "2.9,1.0,0", "4.5,1.5"), &frozen);
        let off_map = plan_on_map(&query(yaml.clone(), "7,1,0", "4.5,1.5"), &frozen);
        let goal_off = plan_on_map(&query(yaml.clone(), "1.5,1.5,0", "4.5,-1"), &frozen);
        std::fs::remove_dir_all(yaml.parent().unwrap()).unwrap();
        for blocked in [on_wall, near_wall] {
            let err = blocked.unwrap_err();
            assert!(matches!(
                err,
                PathCommandError::Plan(PlanError::StartBlocked)
            ));
            assert!(err.to_string().contains("start is on an obstacle"), "{err}");
        }
        let err = off_map.unwrap_err();
        assert!(
            err.to_string()
                .contains("start (7, 1) is outside the map, which covers x 0..6"),
            "{err}"
        );
        assert!(
            goal_off
                .unwrap_err()
                .to_string()
                .contains("the goal (4.5, -1)")
        );
    }

    #[test]
    fn a_missing_map_file_is_named_in_the_error() {
        let q = query(PathBuf::from("no-such-dir/room.yaml"), "0.5,0.5,0", "1,1");
        let err = plan_on_map(&q, &frozen).unwrap_err();
        assert!(matches!(err, PathCommandError::Map(_)));
        assert!(err.to_string().contains("no-such-dir/room.yaml"), "{err}");
    }

    #[test]
    fn malformed_or_unbounded_numbers_are_refused_with_what_was_wrong() {
        let starts: [(&str, &str); 7] = [
            ("1,2", "has 2 values, not 3"),
            ("a,0,0", "\"a\" is not a number"),
            ("NaN,0,0", "not a finite number"),
            ("0,inf,0", "not a finite number"),
            ("1e7,0,0", "beyond"),
            ("0,0,400", "heading 400 is beyond"),
            ("", "has 1 values, not 3"),
        ];
        for (text, why) in starts {
            let err = parse_start(text).unwrap_err().to_string();
            assert!(
                err.starts_with("--start") && err.contains(why),
                "{text}: {err}"
            );
        }
        let goals: [(&str, &str); 3] = [
            ("1", "has 1 values, not 2"),
            ("1,nan", "not a finite number"),
            ("1,2,3", "has 3 values"),
        ];
        for (text, why) in goals {
            let err = parse_goal(text).unwrap_err().to_string();
            assert!(
                err.starts_with("--goal") && err.contains(why),
                "{text}: {err}"
            );
        }
        let pose = parse_start(" 1.5, -2 ,90").unwrap();
        assert_eq!((pose.x, pose.y), (1.5, -2.0));
        assert!((pose.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_flags_are_refused_before_the_map_is_read() {
        let mut q = query(PathBuf::from("no-such-dir/room.yaml"), "0.5,0.5,0", "1,1");
        q.margin_cells = Some(65);
        let err = plan_on_map(&q, &frozen).unwrap_err();
        assert!(
            err.to_string().contains("margin_cells must be 0..=64"),
            "{err}"
        );
        q.margin_cells = None;
        for ms in [0, MAX_TIME_LIMIT_MS + 1] {
            q.time_limit_ms = ms;
            let err = plan_on_map(&q, &frozen).unwrap_err();
            assert!(matches!(err, PathCommandError::TimeLimit(_)), "{err}");
        }
    }
}

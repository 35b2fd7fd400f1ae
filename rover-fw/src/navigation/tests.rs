//! The navigator's cycle with fake eyes: each image cell is an obstacle when the
//! ground it shows (projected through the rig from the pose the test puts the
//! rover at) lies inside one of the obstacles the test has made visible.

use std::cell::Cell;
use std::time::Duration;

use super::navigator::{
    Eyes, NavFailure, NavPhase, Navigator, NavigatorSettings, PlanReason, Sighting,
};
use crate::nav::{Point, Pose};
use crate::path::PlannerConfig;
use crate::perception::mapping::adjust_consecutive;
use crate::perception::{
    CameraMount, CameraView, CellProbabilities, CellSize, MapConfig, MappingConfig, PanTilt,
    StereoRig,
};

/// 160x120 frames in 8-pixel cells: hal-sim's 60-degree pair, scaled down.
const WIDTH: usize = 160;
const HEIGHT: usize = 120;
const CELL: usize = 8;

fn rig() -> StereoRig {
    let mount = |lateral_offset_m| CameraMount {
        pan_axis_forward_m: 0.10,
        pan_axis_left_m: 0.0,
        height_m: 0.45,
        lateral_offset_m,
        focal_px: 125.0,
        image_width_px: WIDTH,
        image_height_px: HEIGHT,
    };
    StereoRig {
        left: mount(0.06),
        right: mount(-0.06),
    }
}

fn pan_tilt() -> PanTilt {
    PanTilt {
        pan_rad: 0.0,
        tilt_from_vertical_rad: 70f64.to_radians(),
    }
}

fn settings() -> NavigatorSettings {
    NavigatorSettings {
        map: MapConfig::default(),
        mapping: MappingConfig {
            max_range_m: 2.5,
            ..MappingConfig::default()
        },
        planner: PlannerConfig::default(),
        rig: rig(),
        pan_tilt: pan_tilt(),
        plan_budget: Duration::from_secs(5),
        unknown_speed_mps: 0.05,
        arrival_tolerance_m: 0.15,
        detour_m: 1.0,
        give_up_cycles: 3,
    }
}

/// A round obstacle on the ground.
#[derive(Clone, Copy)]
struct Disc {
    centre: Point,
    radius_m: f64,
}

/// Fake eyes: the ground of the visible discs, seen from `pose`.
struct FakeEyes {
    pose: Pose,
    discs: Vec<Disc>,
    blind: bool,
    /// Frames come back as taken while the rover moved too far to place them.
    smeared: bool,
    looks: Cell<u32>,
}

impl FakeEyes {
    fn new() -> Self {
        Self {
            pose: Pose::default(),
            discs: Vec::new(),
            blind: false,
            smeared: false,
            looks: Cell::new(0),
        }
    }

    fn frame(&self, view: &CameraView) -> CellProbabilities {
        let (cols, rows) = (WIDTH / CELL, HEIGHT / CELL);
        let mut probabilities = Vec::with_capacity(cols * rows);
        for row in 0..rows {
            for col in 0..cols {
                let centre = (
                    (col as f64 + 0.5) * CELL as f64,
                    (row as f64 + 0.5) * CELL as f64,
                );
                let hit = view.ground_point(centre.0, centre.1).is_some_and(|g| {
                    self.discs
                        .iter()
                        .any(|d| g.distance_to(d.centre) <= d.radius_m)
                });
                probabilities.push(if hit { 0.95 } else { 0.05 });
            }
        }
        CellProbabilities {
            cols,
            rows,
            cell: CellSize::square(CELL),
            probabilities,
        }
    }
}

impl Eyes for FakeEyes {
    fn look(&mut self, pose_now: &dyn Fn() -> Pose) -> Result<[Option<Sighting>; 2], String> {
        self.looks.set(self.looks.get() + 1);
        if self.blind {
            return Err("camera gave no frame within 5000 ms".into());
        }
        let pose = pose_now();
        if self.smeared {
            return Ok([None, None]);
        }
        let [left, right] = rig().views(pose, pan_tilt());
        Ok([left, right].map(|view| {
            Some(Sighting {
                pose,
                cells: self.frame(&view),
            })
        }))
    }
}

fn clock() -> impl Fn() -> Duration {
    crate::path::monotonic_clock()
}

fn step(nav: &mut Navigator, eyes: &mut FakeEyes, pose: Pose) -> super::navigator::StepReport {
    eyes.pose = pose;
    nav.step(&|| pose, eyes, &clock())
}

/// Least distance from the path's waypoints to `disc`'s edge.
fn clearance_of(nav: &Navigator, disc: Disc) -> f64 {
    nav.path()
        .iter()
        .map(|w| Point::new(w.x, w.y).distance_to(disc.centre) - disc.radius_m)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_first_cycle_plans_to_the_goal_and_a_clear_path_is_kept() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    nav.set_goal(Point::new(2.5, 0.0));
    let first = step(&mut nav, &mut eyes, Pose::default());
    assert_eq!(first.planned, Some(PlanReason::NoPath));
    assert_eq!(first.phase, NavPhase::Driving);
    let plan = first.publish.expect("the first plan is published");
    let last = plan.waypoints.last().expect("waypoints");
    assert!(last.point.distance_to(Point::new(2.5, 0.0)) < 0.05 && last.required);
    // The ground just ahead was never seen: it is driven at the unknown speed;
    // what the cameras saw free is driven at cruise.
    let speeds: Vec<f64> = plan.waypoints.iter().map(|w| w.speed_mps).collect();
    assert_eq!(speeds[0], 0.05, "{speeds:?}");
    assert!(
        speeds.contains(&PlannerConfig::default().cruise_speed_mps),
        "{speeds:?}"
    );
    let second = step(&mut nav, &mut eyes, Pose::default());
    assert_eq!(second.planned, None, "a clear path is not planned again");
    assert_eq!(second.publish, None, "nothing changed, nothing is sent");
    assert_eq!((nav.plans(), nav.replans()), (1, 0));
}

#[test]
fn an_obstacle_seen_on_the_path_makes_a_replan_around_it() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    nav.set_goal(Point::new(3.0, 0.0));
    assert!(step(&mut nav, &mut eyes, Pose::default()).publish.is_some());
    let cup = Disc {
        centre: Point::new(1.4, 0.0),
        radius_m: 0.12,
    };
    assert!(
        clearance_of(&nav, cup) < 0.0,
        "the straight path crosses it"
    );
    eyes.discs.push(cup);
    let pose = Pose {
        x: 0.2,
        y: 0.0,
        heading: 0.0,
    };
    let report = step(&mut nav, &mut eyes, pose);
    assert_eq!(report.planned, Some(PlanReason::Blocked));
    assert!(report.publish.is_some());
    assert_eq!((nav.plans(), nav.replans()), (2, 1));
    // The new path keeps the margin (4 cells) from the cup's cells.
    let clearance = clearance_of(&nav, cup);
    assert!(clearance > 0.15, "clearance {clearance:.3} m");
    let map_closest = nav.closest_approach_m().expect("an obstacle is on the map");
    assert!(map_closest > 1.0, "{map_closest}");
    // Seen again from the same place, the new path holds.
    assert_eq!(step(&mut nav, &mut eyes, pose).planned, None);
}

#[test]
fn frames_taken_while_the_rover_moved_too_far_stay_off_the_map_and_are_counted() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    nav.set_goal(Point::new(3.0, 0.0));
    assert!(step(&mut nav, &mut eyes, Pose::default()).publish.is_some());
    let cup = Disc {
        centre: Point::new(1.4, 0.0),
        radius_m: 0.12,
    };
    eyes.discs.push(cup);
    eyes.smeared = true;
    let pose = Pose {
        x: 0.2,
        y: 0.0,
        heading: 0.0,
    };
    let report = step(&mut nav, &mut eyes, pose);
    assert_eq!(report.planned, None, "nothing new is on the map");
    assert_eq!(nav.frames_dropped(), 2);
    assert_eq!(nav.replans(), 0);
    // Once the frames can be placed, the cup is seen and the path goes round it.
    eyes.smeared = false;
    assert_eq!(
        step(&mut nav, &mut eyes, pose).planned,
        Some(PlanReason::Blocked)
    );
    assert_eq!(nav.frames_dropped(), 2);
}

#[test]
fn a_frame_is_placed_only_when_the_rover_barely_moved_while_it_was_taken() {
    use super::eyes::moved_too_far;
    let at = |x: f64, y: f64, heading_deg: f64| Pose {
        x,
        y,
        heading: heading_deg.to_radians(),
    };
    assert!(!moved_too_far(at(1.0, 1.0, 10.0), at(1.02, 1.0, 11.5)));
    assert!(
        moved_too_far(at(1.0, 1.0, 10.0), at(1.0, 1.0, 12.5)),
        "turned"
    );
    assert!(
        moved_too_far(at(1.0, 1.0, 10.0), at(1.04, 1.0, 10.0)),
        "drove"
    );
    // Across the wrap at pi a small turn stays small.
    assert!(!moved_too_far(at(0.0, 0.0, 179.5), at(0.0, 0.0, -179.5)));
    assert!(
        moved_too_far(at(0.0, 0.0, 0.0), at(f64::NAN, 0.0, 0.0)),
        "not a number"
    );
}

#[test]
fn an_obstacle_beside_the_path_does_not_make_a_replan() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    nav.set_goal(Point::new(3.0, 0.0));
    step(&mut nav, &mut eyes, Pose::default());
    eyes.discs.push(Disc {
        centre: Point::new(1.4, 0.6),
        radius_m: 0.12,
    });
    let report = step(&mut nav, &mut eyes, Pose::default());
    assert_eq!(report.planned, None);
    assert_eq!(nav.replans(), 0);
    assert!(nav.closest_approach_m().is_some(), "it is on the map");
}

#[test]
fn a_wall_across_holds_the_wheels_then_gives_the_goal_up_with_the_planner_reason() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    // Wider than the planning window (1 m beyond the rover and the goal).
    eyes.discs = (0..25)
        .map(|i| Disc {
            centre: Point::new(1.2, -3.0 + 0.25 * f64::from(i)),
            radius_m: 0.15,
        })
        .collect();
    nav.set_goal(Point::new(3.0, 0.0));
    for cycle in 1..=2 {
        let report = step(&mut nav, &mut eyes, Pose::default());
        assert_eq!(report.phase, NavPhase::Waiting, "cycle {cycle}");
        let plan = report.publish.expect("the hold is published");
        assert!(plan.waypoints.is_empty(), "an empty plan holds the wheels");
    }
    let report = step(&mut nav, &mut eyes, Pose::default());
    match &report.phase {
        NavPhase::Failed(NavFailure::NoPath { reason, cycles }) => {
            assert_eq!(*cycles, 3);
            assert!(reason.contains("no path"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    let looks = eyes.looks.get();
    assert_eq!(step(&mut nav, &mut eyes, Pose::default()).publish, None);
    assert_eq!(eyes.looks.get(), looks, "a failed goal is not worked on");
    // A new goal starts afresh (the wall is still on the map).
    nav.set_goal(Point::new(0.0, -0.8));
    assert_eq!(
        step(&mut nav, &mut eyes, Pose::default()).planned,
        Some(PlanReason::NoPath)
    );
}

#[test]
fn blind_cycles_are_ridden_out_and_then_the_goal_is_given_up() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    nav.set_goal(Point::new(2.0, 0.0));
    step(&mut nav, &mut eyes, Pose::default());
    eyes.blind = true;
    for _ in 0..2 {
        let report = step(&mut nav, &mut eyes, Pose::default());
        assert_eq!(report.phase, NavPhase::Driving, "the map still holds");
    }
    eyes.blind = false;
    step(&mut nav, &mut eyes, Pose::default());
    eyes.blind = true;
    for _ in 0..2 {
        step(&mut nav, &mut eyes, Pose::default());
    }
    let report = step(&mut nav, &mut eyes, Pose::default());
    assert!(
        matches!(
            report.phase,
            NavPhase::Failed(NavFailure::Blind { cycles: 3, .. })
        ),
        "{:?}",
        report.phase
    );
    assert_eq!(report.publish.map(|p| p.waypoints.len()), Some(0));
}

#[test]
fn the_goal_within_the_tolerance_is_arrived_and_stop_forgets_it() {
    let mut nav = Navigator::new(settings()).unwrap();
    let mut eyes = FakeEyes::new();
    nav.set_goal(Point::new(1.0, 0.0));
    step(&mut nav, &mut eyes, Pose::default());
    let near = Pose {
        x: 0.9,
        y: 0.05,
        heading: 0.0,
    };
    assert_eq!(step(&mut nav, &mut eyes, near).phase, NavPhase::Arrived);
    nav.stop();
    let report = step(&mut nav, &mut eyes, near);
    assert_eq!((report.phase, report.publish), (NavPhase::Idle, None));
}

#[test]
fn a_run_goes_on_across_cells_the_detector_missed_and_only_its_foot_stays_an_obstacle() {
    use crate::perception::RunAdjustment;
    // One column, rows top to bottom: a run from the bottom with two misses.
    let mut cells = CellProbabilities {
        cols: 1,
        rows: 6,
        cell: CellSize::square(8),
        probabilities: vec![0.9, 0.9, 0.1, 0.1, 0.9, 0.9],
    };
    let adjustment = RunAdjustment {
        threshold: 0.5,
        decay: 0.3,
        floor: 0.3,
    };
    adjust_consecutive(&mut cells, &adjustment, super::navigator::RUN_BRIDGE_CELLS);
    let p = &cells.probabilities;
    assert!((p[5] - 0.9).abs() < 1e-6, "the foot keeps its value: {p:?}");
    assert!(
        p[..5].iter().all(|&v| v < 0.5),
        "the rest is no obstacle: {p:?}"
    );
    // Three misses end the run: a new one starts at full strength.
    let mut far = CellProbabilities {
        probabilities: vec![0.9, 0.1, 0.1, 0.1, 0.9],
        rows: 5,
        ..cells.clone()
    };
    adjust_consecutive(&mut far, &adjustment, super::navigator::RUN_BRIDGE_CELLS);
    assert!(
        (far.probabilities[0] - 0.9).abs() < 1e-6,
        "{:?}",
        far.probabilities
    );
}

#[test]
fn a_partial_path_driven_to_its_end_is_extended_towards_the_goal() {
    let mut settings = settings();
    settings.plan_budget = Duration::from_millis(3);
    let mut nav = Navigator::new(settings).unwrap();
    let mut eyes = FakeEyes::new();
    // A cup on the straight line: the search has to work round it.
    eyes.discs.push(Disc {
        centre: Point::new(1.4, 0.0),
        radius_m: 0.12,
    });
    nav.set_goal(Point::new(3.0, 0.0));
    // A clock that runs a millisecond a reading: the search stops early.
    let ticks = Cell::new(0u64);
    let slow_clock = || {
        ticks.set(ticks.get() + 1);
        Duration::from_millis(ticks.get())
    };
    eyes.pose = Pose::default();
    let first = nav.step(&Pose::default, &mut eyes, &slow_clock);
    assert_eq!(first.planned, Some(PlanReason::NoPath), "{:?}", first.phase);
    let end = *nav.path().last().expect("a partial path");
    let goal = Point::new(3.0, 0.0);
    assert!(
        Point::new(end.x, end.y).distance_to(goal) > 0.5,
        "partial: {end:?}"
    );
    // Driven along to its end, the rest is planned (with time enough now: a
    // clock that runs a microsecond a reading, whatever the machine's load).
    let fine_ticks = Cell::new(0u64);
    let fine_clock = || {
        fine_ticks.set(fine_ticks.get() + 1);
        Duration::from_micros(fine_ticks.get())
    };
    let partial: Vec<_> = nav.path().to_vec();
    let mut extended = None;
    for pair in partial.windows(2) {
        let heading = (pair[1].y - pair[0].y).atan2(pair[1].x - pair[0].x);
        let at = Pose {
            x: pair[0].x,
            y: pair[0].y,
            heading,
        };
        eyes.pose = at;
        let report = nav.step(&|| at, &mut eyes, &fine_clock);
        if report.planned.is_some() {
            extended = report.planned;
            break;
        }
    }
    assert_eq!(extended, Some(PlanReason::Exhausted));
    let last = *nav.path().last().expect("a path");
    assert!(
        Point::new(last.x, last.y).distance_to(goal) < 0.05,
        "{last:?}"
    );
    assert_eq!(nav.replans(), 1);
}

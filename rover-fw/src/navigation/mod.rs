//! The navigation loop (thesis chapter 6, Figure 6.1): at 2-5 Hz both cameras are
//! captured, each frame's cells classified by the obstacle detector, the cells
//! projected from the believed pose onto the grid map, the current path checked
//! against the map, and a new path planned when the old one is blocked, used up
//! or missing; the path's waypoints and speeds go to goal management as its plan.
//!
//! - [`navigator`]: one cycle as a step function, time and eyes injected.
//! - [`eyes`]: the cameras and the detector behind the navigator's [`Eyes`].
//! - [`nav_loop`]: the thread that steps it and the handle that feeds it goals.
//!
//! **Unknown cells.** The map starts unknown beyond what the cameras see, and the
//! ground within about half a metre of the rover is never in view. The planner
//! may cross unknown cells (as the thesis's does) but the rover drives them at
//! `navigation.unknown_speed_mps`, not cruise: every cycle the speeds of the path
//! ahead are recomputed from the map (unknown slow, near an obstacle slow, free
//! cruise) and sent again when they change, and the path is re-planned as soon
//! as a waypoint ahead turns out to lie on an obstacle or its margin. The thesis's
//! own schedule (speed 0 from the first unknown cell: stop and look) would stop the
//! rover at its first step, since the ground just ahead of it is always unknown at
//! the start.
//!
//! **Blocked.** A path is blocked when a waypoint ahead of the rover, or the
//! straight line between two of them, touches an obstacle or margin cell (or
//! leaves the planning window). A path that ends short of the goal (the planner's
//! time ran out) is extended when the rover is two waypoints from its end.
//!
//! **Giving up.** No path, a path that gets no nearer the goal, or no frames, for
//! `navigation.give_up_cycles` cycles in a row: the wheels are held and the goal is
//! reported failed with the planner's (or the camera's) reason.

pub mod eyes;
pub mod nav_loop;
pub mod navigator;

#[cfg(test)]
mod tests;

use std::time::Duration;

pub use eyes::CameraEyes;
pub use nav_loop::{LoopParts, NavLoop, NavLoopStatus, PanTiltServos};
pub use navigator::{
    Eyes, NavFailure, NavPhase, Navigator, NavigatorSettings, PlanReason, Sighting,
};

use crate::config::Config;
use crate::path::PlannerConfig;
use crate::perception::{CameraMount, MapConfig, MappingConfig, PanTilt, RunAdjustment, StereoRig};

/// Servo position of the pan-tilt unit's neutral.
const SERVO_NEUTRAL: f64 = 128.0;

/// The pan-tilt angles of servo positions `pan` and `tilt` under `config`'s
/// calibration.
pub fn pan_tilt_of(config: &Config, pan: u8, tilt: u8) -> PanTilt {
    let c = &config.navigation.cameras;
    let deg = |position: u8| (f64::from(position) - SERVO_NEUTRAL) / c.counts_per_degree;
    PanTilt {
        pan_rad: deg(pan).to_radians(),
        tilt_from_vertical_rad: (90.0 + c.tilt_neutral_deg + deg(tilt)).to_radians(),
    }
}

/// The stereo pair of `config`: `[navigation.cameras]` with the frame size of
/// `[camera]`.
pub fn rig_of(config: &Config) -> StereoRig {
    let c = &config.navigation.cameras;
    let mount = |lateral_offset_m| CameraMount {
        pan_axis_forward_m: c.forward_m,
        pan_axis_left_m: 0.0,
        height_m: c.height_m,
        lateral_offset_m,
        focal_px: c.focal_px,
        image_width_px: config.camera.width as usize,
        image_height_px: config.camera.height as usize,
    };
    StereoRig {
        left: mount(c.baseline_m / 2.0),
        right: mount(-c.baseline_m / 2.0),
    }
}

/// The navigator's settings from a whole config.
pub fn settings_of(config: &Config) -> NavigatorSettings {
    let n = &config.navigation;
    let goal = &config.nav.goal;
    NavigatorSettings {
        map: MapConfig {
            resolution_m: n.cell_m,
            margin_cells: n.margin_cells,
            ..MapConfig::default()
        },
        mapping: MappingConfig {
            max_range_m: n.max_range_m,
            adjustment: RunAdjustment {
                decay: n.run_decay,
                floor: n.run_floor,
                ..RunAdjustment::default()
            },
        },
        planner: PlannerConfig {
            cruise_speed_mps: goal.cruise_speed_mps,
            slow_speed_mps: n.slow_speed_mps,
            waypoint_spacing_m: goal.waypoint_spacing_m,
            unknown_traversable: true,
            ..PlannerConfig::default()
        },
        rig: rig_of(config),
        pan_tilt: pan_tilt_of(config, n.pan_position, n.tilt_position),
        plan_budget: Duration::from_millis(u64::from(n.plan_time_limit_ms)),
        unknown_speed_mps: n.unknown_speed_mps,
        arrival_tolerance_m: config.agent.arrival_tolerance_m,
        detour_m: n.detour_m,
        give_up_cycles: n.give_up_cycles,
    }
}

//! Rover firmware: device drivers, navigation and the agent side of the link.
//!
//! - [`drivers`]: the SV203 servo boards, the 3DM-GX1 IMU and the AM9513A counter
//!   board, each generic over its bus.
//! - [`nav`]: the navigation algorithms of thesis chapter 6, one per file, with no
//!   threads, ports or clock.
//! - [`runtime`]: what runs them on a rover: the clock, the hardware traits and
//!   their adapters to the drivers, the shared state, the loops and the failsafe.
//! - [`perception`]: obstacle detection from the cameras, projection of image cells
//!   onto the ground and the grid map (thesis 6.1-6.2).
//! - [`path`]: A* over window waypoints with Hermite-curve checks and a speed
//!   schedule (thesis 6.3).
//! - [`navigation`]: the loop of thesis chapter 6 that ties them together: the
//!   cameras onto the map, the path checked and re-planned, the plan to goal
//!   management.
//! - [`agent`]: the rover as a mission agent: the link client, the state machine of
//!   the executive's commands, the task routines and the link failsafes.
//! - [`config`]: the rover's config file, checked at load.
//! - [`app`]: the `rover-fw` commands.

pub mod agent;
pub mod app;
pub mod config;
pub mod drivers;
pub mod nav;
pub mod navigation;
pub mod path;
pub mod perception;
pub mod runtime;

//! The `rover-fw` commands: what the binary does, on top of the drivers, the
//! navigation algorithms and the runtime.
//!
//! - `rover-fw check` ([`check`]): open every configured device and report what
//!   answers.
//! - `rover-fw drive` ([`drive`], [`drive_command`]): drive a waypoint list with the
//!   onboard stack on the real devices, reading the simulator's ground truth
//!   ([`truth`]) when it runs on hal-sim.
//!
//! - `rover-fw navigate` ([`navigate`]): one Goto through the navigation loop
//!   ([`crate::navigation`], built by [`nav_setup`]), with the re-plans, the
//!   closest approach and the simulator's collisions in its report.
//! - `rover-fw path` ([`path`]): plan one path on a map file and print it.
//! - `rover-fw train` and `rover-fw evaluate` ([`train`]): train the obstacle
//!   network on labelled frames and write the model file; score a model.
//! - `rover-fw run` ([`run`]): the rover as a mission agent, on the link to the
//!   base station (the agent itself is [`crate::agent`]).
//!
//! [`cli`] is the command line itself: the only place that knows the flags.
//! [`devices`] opens the devices for the commands that drive; [`device_error`] is
//! what every command reports when a device fails.

pub mod base;
pub mod check;
pub mod cli;
pub mod device_error;
pub mod devices;
pub mod drive;
pub mod drive_command;
pub mod nav_setup;
pub mod navigate;
pub mod path;
pub mod run;
pub mod train;
pub mod truth;

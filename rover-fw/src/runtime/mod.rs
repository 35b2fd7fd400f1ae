//! What runs the navigation algorithms on a rover (thesis section 6.7, the
//! threads and their shared variables of table 6.1).
//!
//! - [`clock`]: the robot clock, injectable so a run replays exactly.
//! - [`hardware`]: what the loops need from the devices, as traits;
//!   [`adapters`] puts the real drivers behind them; [`servo_writer`] gives the
//!   SV203 line a thread of its own.
//! - [`shared`]: the shared state (table 6.1) and loop statistics;
//!   [`failsafe`]: the stop any loop can pull, and the record of whether it went out.
//! - [`tasks`]: the loops' bodies around the [`crate::nav`] algorithms;
//!   [`runner`] runs them at their rates, threaded or in lockstep; [`stack`]
//!   builds the three of them over one shared state.
//! - [`drive_path`]: drives a path with the stack until it is done.

pub mod adapters;
pub mod clock;
pub mod drive_path;
pub mod failsafe;
pub mod hardware;
pub mod runner;
pub mod servo_writer;
pub mod shared;
pub mod stack;
pub mod tasks;

#[cfg(test)]
mod closed_loop_tests;
#[cfg(test)]
mod test_plant;

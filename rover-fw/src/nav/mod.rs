//! Navigation on the rover: localisation, control and goal management (thesis
//! chapter 6, sections 6.4-6.7).
//!
//! The algorithms are plain structs with a `step` method and no knowledge of
//! threads, serial ports or the clock: [`heading`], [`dead_reckoning`],
//! [`position_control`], [`speed_control`], [`goal`]. The loops that run them at
//! their rates, the state they share and the hardware they need are in
//! [`tasks`], [`runner`], [`shared`] and [`hardware`]; [`stack`] puts
//! them together. `rover-fw drive` is [`drive`] (hardware-independent) and
//! [`drive_command`] (the real drivers through [`adapters`], the simulator's
//! ground truth through [`truth`]).

pub mod ackermann;
pub mod adapters;
pub mod clock;
pub mod config;
pub mod dead_reckoning;
pub mod drive;
pub mod drive_command;
pub mod encoder_stall;
pub mod filter;
pub mod goal;
pub mod hardware;
pub mod heading;
pub mod pose;
pub mod position_control;
pub mod runner;
pub mod shared;
pub mod speed_control;
pub mod stack;
pub mod tasks;
pub mod truth;

#[cfg(test)]
mod closed_loop_tests;
#[cfg(test)]
mod test_plant;

pub use config::{NavConfig, NavConfigError};
pub use pose::{Point, Pose};

//! Rover firmware: device drivers, navigation and the agent side of the link.

pub mod config;
pub mod drivers;
pub mod nav;
pub mod perception;
pub mod path;

//! The rover as a mission agent (`rover-fw run`): the link client, the state
//! machine that turns the executive's commands into drives and tasks, the task
//! routines and the failsafes of the link (spec/protocol.md).
//!
//! | file | what |
//! |---|---|
//! | [`mission`] | the state machine: Goto, Stop, Execute, link timeout, faults (no I/O) |
//! | [`energy`] | the energy model the Updates report |
//! | [`link`] | the link client: protocol's link core, Hello and session, reconnects |
//! | [`transport`] | TCP and serial-radio transports |
//! | [`key_file`] | the signing key file, checked as the base station checks its own |
//! | [`body`] | the navigation stack as the agent drives it, in the mission frame |
//! | [`tasks`], [`picture`] | task execution; the thesis's picture routine |
//! | [`camera`] | the camera trait, hal-sim's cameras and a V4L2 device |
//! | [`runner`] | one agent step: messages in, effects out, images paced |

pub mod body;
pub mod camera;
pub mod energy;
pub mod key_file;
pub mod link;
pub mod mission;
pub mod picture;
pub mod runner;
pub mod tasks;
pub mod transport;

#[cfg(test)]
mod tests;

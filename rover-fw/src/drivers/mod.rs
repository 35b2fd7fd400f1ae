//! Device drivers of the rover (devices.md): the SV203 servo boards, the
//! 3DM-GX1 IMU and the AM9513A counter board, each generic over its bus.
//!
//! The serial devices talk through embedded-hal-nb's serial traits and wait through
//! embedded-hal's `DelayNs`; the counter board through [`counter::PortIo`].
//! [`serial`] provides those traits for Linux serial ports and [`mock`] in memory.

pub mod counter;
pub mod gx1;
pub mod mock;
pub mod nb_io;
pub mod serial;
pub mod sv203;

#[cfg(test)]
mod vectors;

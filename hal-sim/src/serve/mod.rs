//! The running simulator: the world and the devices in real time in background
//! threads, served on raw pseudo-terminals (SV203, 3DM-GX1) and Unix sockets (the
//! counter board's port bus, the control socket).

pub(crate) mod control;
pub(crate) mod device_dir;
pub(crate) mod portbus;
pub(crate) mod pty;
pub(crate) mod serial_server;
pub(crate) mod servo_log;
pub(crate) mod simulator;

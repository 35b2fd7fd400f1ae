//! The simulated world: the world file and its checks, the rover's kinematics, the
//! IMU and camera models, ground truth and the faults injected on the devices.

mod array_keys;
pub(crate) mod camera;
pub(crate) mod config;
pub(crate) mod faults;
pub(crate) mod imu;
pub(crate) mod rover;
pub(crate) mod truth;
mod validation;

//! A simulated rover world with byte-faithful device emulators on pseudo-terminals.
//!
//! The crate has two layers:
//!
//! - **Time-driven state machines** that know nothing about threads or ptys, so unit
//!   tests can run them faster than real time: [`RoverWorld::step`] (kinematics, slip,
//!   encoders), [`Sv203Pair::feed`] / [`Sv203Pair::poll`], [`Gx1::feed`] / [`Gx1::poll`],
//!   and [`CounterBoard`] with its port bus ([`PortBus::read_port`] /
//!   [`PortBus::write_port`]). Time is a [`std::time::Duration`] since power-up,
//!   passed in by the caller.
//! - **The [`Simulator`]**, which runs those in real time in background threads and
//!   serves them on raw pseudo-terminals (SV203, 3DM-GX1) and Unix sockets (counter
//!   board port bus, control socket), paced at the real baud rates.
//!
//! Conventions: world frame x magnetic north / y west / z up (the earth field points
//! along +x, so IMU yaw 0 faces +x), heading counter-clockwise positive in radians,
//! 0 along +x; rover frame x forward, y left. The IMU is mounted with its
//! yaw axis reversed (`yaw_sign = -1`): the gyro z rate it reports is minus the
//! rover's yaw rate and its yaw angle is minus the rover's heading.

mod am9513;
mod camera;
mod control;
mod counter_board;
mod error;
mod faults;
mod gx1;
mod gx1_frame;
mod imu;
mod portbus;
mod pty;
mod rover;
mod serial_server;
mod servo_log;
mod simulator;
mod sv203;
mod truth;
mod world;
mod world_validation;

pub use am9513::{Am9513, CounterRegisters};
pub use camera::{CameraSide, Image, render_camera};
pub use counter_board::{CounterBoard, CounterBoardState, PortBus, PortError};
pub use error::{SimError, WorldError};
pub use faults::{Device, Faults};
pub use gx1::{Gx1, Gx1Reply, Gx1Stats};
pub use gx1_frame::{checksum, frame};
pub use imu::{ImuModel, ImuReading};
pub use portbus::CounterStats;
pub use rover::{Kinematics, RoverWorld, ServoTargets, StepOutput};
pub use servo_log::SERVO_EVENT_CAPACITY;
pub use simulator::{DevicePaths, ServoEvent, Simulator, StartOptions};
pub use sv203::{ServoChange, Sv203Output, Sv203Pair, Sv203Stats};
pub use truth::{GroundTruth, ObjectTruth, WheelTruth};
pub use world::{
    CameraConfig, CounterConfig, EncoderConfig, Gx1Config, ImuConfig, LightingConfig, ObjectKind,
    ObstacleObject, PhysicsConfig, RoverGeometry, SerialConfig, SlipConfig, StartPose, Sv203Config,
    World, WorldFaults,
};

//! A simulated rover world with byte-faithful device emulators on pseudo-terminals.
//!
//! The crate has two layers:
//!
//! - **Time-driven state machines** that know nothing about threads or ptys, so unit
//!   tests can run them faster than real time: [`RoverWorld::step`] (kinematics, slip,
//!   encoders), [`Sv203Pair::feed`] / [`Sv203Pair::poll`], [`Gx1::feed`] / [`Gx1::poll`],
//!   and [`CounterBoard`] with its port bus ([`PortBus::read_port`] /
//!   [`PortBus::write_port`]). Time is a [`std::time::Duration`] since power-up,
//!   passed in by the caller. The devices live in `devices/` (`sv203`, `gx1`,
//!   `counter`), the world they sense in `world/` (world file and its checks, rover
//!   physics, IMU, cameras, ground truth, faults).
//! - **The [`Simulator`]** (`serve/`), which runs those in real time in background
//!   threads and serves them on raw pseudo-terminals (SV203, 3DM-GX1) and Unix
//!   sockets (counter board port bus, control socket), paced at the real baud rates.
//!
//! Beside them, [`write_dataset`] (`dataset/`) renders labelled camera frames of
//! random scenes for an obstacle detector with the world's camera model.
//!
//! Every public type is re-exported here at the crate root; [`cli`] is the `hal-sim`
//! command line itself.
//!
//! Conventions: world frame x magnetic north / y west / z up (the earth field points
//! along +x, so IMU yaw 0 faces +x), heading counter-clockwise positive in radians,
//! 0 along +x; rover frame x forward, y left. The IMU is mounted with its
//! yaw axis reversed (`yaw_sign = -1`): the gyro z rate it reports is minus the
//! rover's yaw rate and its yaw angle is minus the rover's heading.

pub mod cli;
mod dataset;
mod devices;
mod error;
mod serve;
mod world;

pub use dataset::{
    CellLabels, DEFAULT_CELL_PX, DatasetOptions, DatasetSummary, MAX_FRAMES, cell_labels,
    frame_stem, write_dataset,
};
pub use devices::counter::am9513::{Am9513, CounterRegisters};
pub use devices::counter::{CounterBoard, CounterBoardState, PortBus, PortError};
pub use devices::gx1::frame::{checksum, frame};
pub use devices::gx1::{Gx1, Gx1Reply, Gx1Stats};
pub use devices::sv203::{ServoChange, Sv203Output, Sv203Pair, Sv203Stats};
pub use error::{DatasetError, SimError, WorldError};
pub use serve::portbus::CounterStats;
pub use serve::servo_log::SERVO_EVENT_CAPACITY;
pub use serve::simulator::{DevicePaths, ServoEvent, Simulator, StartOptions};
pub use world::camera::{CameraSide, Image, ObjectMask, render_camera, render_camera_with_mask};
pub use world::config::{
    CameraConfig, CounterConfig, EncoderConfig, GroundConfig, Gx1Config, ImuConfig, LightingConfig,
    ObjectKind, ObstacleObject, PhysicsConfig, RoverGeometry, SerialConfig, SlipConfig, StartPose,
    Sv203Config, World, WorldFaults,
};
pub use world::faults::{Device, Faults};
pub use world::imu::{ImuModel, ImuReading};
pub use world::rover::{Kinematics, RoverWorld, ServoTargets, StepOutput};
pub use world::truth::{GroundTruth, ObjectTruth, WheelTruth};

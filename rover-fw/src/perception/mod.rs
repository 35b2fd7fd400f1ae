//! Perception: what the cameras see, as obstacle probabilities on a ground map
//! (thesis chapter 6, sections 6.1-6.2).
//!
//! A frame is cut into cells and each cell's six colour features ([`features`]) go
//! through a three-layer network ([`net`], trained by [`training`]) to give an
//! obstacle probability per cell ([`detector`]); a model file ([`model`]) keeps the
//! network with the cell size it was trained on. The cells are projected on the
//! ground through the camera model of eqs. 6.1-6.7 ([`camera`]) and folded into the
//! map ([`mapping`]): a grid allocated tile by tile as the rover moves, with the
//! low-pass update of eq. 6.8 and a safety margin ([`grid_map`]), saved and loaded
//! in the ROS `map_server` format ([`map_file`]).

pub mod camera;
pub mod detector;
pub mod features;
pub mod grid_map;
pub mod map_file;
pub mod mapping;
pub mod model;
pub mod net;
pub mod training;

pub use camera::{CameraMount, CameraView, PanTilt, StereoRig};
pub use detector::{CellProbabilities, ObstacleDetector};
pub use features::{CellFeatures, CellSize, RgbImage, extract_features};
pub use grid_map::{CellIndex, GridMap, MapConfig, MapError};
pub use mapping::{MappingConfig, RunAdjustment, integrate_frame};
pub use model::{ModelError, ObstacleModel, TrainedOn};
pub use net::ObstacleNet;
pub use training::{Sample, TrainConfig, TrainOutcome, train};

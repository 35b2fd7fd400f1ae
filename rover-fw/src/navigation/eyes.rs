//! The navigation loop's eyes on the rover: both cameras of the pair captured one
//! after the other and each frame cut into cells by the obstacle detector.

use super::navigator::{Eyes, Sighting};
use crate::agent::camera::{Camera, Frame};
use crate::config::agent::CameraSide;
use crate::nav::Pose;
use crate::perception::{CellProbabilities, ObstacleDetector, RgbImage};

/// The stereo pair and the detector.
pub struct CameraEyes {
    left: Box<dyn Camera>,
    right: Box<dyn Camera>,
    detector: ObstacleDetector,
    /// Frame size the rig's geometry is for, pixels.
    size: (u32, u32),
}

impl CameraEyes {
    /// Eyes on `left` and `right`, whose frames must be `size` (width, height).
    pub fn new(
        left: Box<dyn Camera>,
        right: Box<dyn Camera>,
        detector: ObstacleDetector,
        size: (u32, u32),
    ) -> Self {
        Self {
            left,
            right,
            detector,
            size,
        }
    }

    fn detect(&mut self, side: &str, frame: &Frame) -> Result<CellProbabilities, String> {
        if (frame.width, frame.height) != self.size {
            return Err(format!(
                "the {side} camera gives {}x{} frames, navigation is calibrated for {}x{} \
                 (camera.width and camera.height)",
                frame.width, frame.height, self.size.0, self.size.1
            ));
        }
        let image = RgbImage::new(frame.width as usize, frame.height as usize, &frame.rgb)
            .map_err(|e| format!("{side} camera frame: {e}"))?;
        self.detector
            .detect(&image)
            .map_err(|e| format!("{side} camera frame: {e}"))
    }
}

/// Most the rover may turn while a frame is taken for it to go on the map, rad:
/// at 2 m a degree moves a cell 3.5 cm sideways.
pub const MAX_TURN_IN_FRAME_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;
/// Most the rover may move while a frame is taken for it to go on the map, m.
pub const MAX_MOVE_IN_FRAME_M: f64 = 0.03;

/// Whether the rover moved too far between `before` and `after` for a frame taken
/// in between to be placed from `before`.
pub fn moved_too_far(before: Pose, after: Pose) -> bool {
    let turn = crate::path::hermite::wrap_angle(after.heading - before.heading).abs();
    let moved = before.position().distance_to(after.position());
    !(turn <= MAX_TURN_IN_FRAME_RAD && moved <= MAX_MOVE_IN_FRAME_M)
}

impl CameraEyes {
    /// One camera's frame with the pose asked just before it; `None` when the
    /// rover moved too far while it was taken (a slow frame on a busy computer
    /// while turning would smear obstacles across the map).
    fn sight(
        &mut self,
        side: CameraSide,
        pose_now: &dyn Fn() -> Pose,
    ) -> Result<Option<Sighting>, String> {
        let (name, camera) = match side {
            CameraSide::Left => ("left", &mut self.left),
            CameraSide::Right => ("right", &mut self.right),
        };
        let before = pose_now();
        let frame = camera.capture().map_err(|e| format!("{name} {e}"))?;
        let after = pose_now();
        if moved_too_far(before, after) {
            return Ok(None);
        }
        let cells = self.detect(name, &frame)?;
        Ok(Some(Sighting {
            pose: before,
            cells,
        }))
    }
}

impl Eyes for CameraEyes {
    fn look(&mut self, pose_now: &dyn Fn() -> Pose) -> Result<[Option<Sighting>; 2], String> {
        let left = self.sight(CameraSide::Left, pose_now)?;
        let right = self.sight(CameraSide::Right, pose_now)?;
        Ok([left, right])
    }
}

//! The navigation loop's eyes on the rover: both cameras of the pair captured one
//! after the other and each frame cut into cells by the obstacle detector.

use super::navigator::Eyes;
use crate::agent::camera::{Camera, Frame};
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

impl Eyes for CameraEyes {
    fn look(&mut self) -> Result<[CellProbabilities; 2], String> {
        let left = self.left.capture().map_err(|e| format!("left {e}"))?;
        let right = self.right.capture().map_err(|e| format!("right {e}"))?;
        Ok([self.detect("left", &left)?, self.detect("right", &right)?])
    }
}

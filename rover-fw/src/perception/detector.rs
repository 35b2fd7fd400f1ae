//! Obstacle detection on a whole frame (thesis 6.1.2): the image split into cells,
//! six colour features per cell, one obstacle probability per cell from the net.

use super::features::{CellSize, FeatureMode, ImageError, RgbImage, extract_features};
use super::net::ObstacleNet;

/// Obstacle probability of every whole cell of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct CellProbabilities {
    /// Cells across.
    pub cols: usize,
    /// Cells down.
    pub rows: usize,
    /// The cell size, pixels.
    pub cell: CellSize,
    /// Row-major probabilities, row 0 at the top of the image.
    pub probabilities: Vec<f32>,
}

impl CellProbabilities {
    /// The probability of the cell at (`col`, `row`).
    pub fn get(&self, col: usize, row: usize) -> Option<f32> {
        if col < self.cols && row < self.rows {
            self.probabilities.get(row * self.cols + col).copied()
        } else {
            None
        }
    }

    /// The probability of the cell holding pixel (`x`, `y`) (continuous pixel
    /// coordinates, origin at the image's top-left corner); `None` outside the cells.
    pub fn at_pixel(&self, x: f64, y: f64) -> Option<f32> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let col = (x / self.cell.width_px as f64) as usize;
        let row = (y / self.cell.height_px as f64) as usize;
        self.get(col, row)
    }
}

/// The per-frame detector: a trained network and the cell size it was trained on.
#[derive(Debug, Clone)]
pub struct ObstacleDetector {
    net: ObstacleNet,
    cell: CellSize,
    features: FeatureMode,
    scratch: Vec<f32>,
}

impl ObstacleDetector {
    /// A detector cutting frames into `cell`-sized cells, with absolute features.
    pub fn new(net: ObstacleNet, cell: CellSize) -> Result<Self, ImageError> {
        Ok(Self {
            net,
            cell: cell.validate()?,
            features: FeatureMode::Absolute,
            scratch: Vec::new(),
        })
    }

    /// The same detector expressing features in `mode` (the one its network was
    /// trained with).
    pub fn with_features(mut self, mode: FeatureMode) -> Self {
        self.features = mode;
        self
    }

    /// How features are expressed.
    pub fn features(&self) -> FeatureMode {
        self.features
    }

    /// The cell size.
    pub fn cell(&self) -> CellSize {
        self.cell
    }

    /// The network.
    pub fn net(&self) -> &ObstacleNet {
        &self.net
    }

    /// Obstacle probabilities of every whole cell of `image`: features in one pass,
    /// then one batched forward pass.
    pub fn detect(&mut self, image: &RgbImage<'_>) -> Result<CellProbabilities, ImageError> {
        let mut grid = extract_features(image, self.cell)?;
        self.features.apply(&mut grid.features);
        self.net.forward_batch(&grid.features, &mut self.scratch);
        Ok(CellProbabilities {
            cols: grid.cols,
            rows: grid.rows,
            cell: grid.cell,
            probabilities: self.scratch.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::training::tests::lab_scene;
    use crate::perception::training::{TrainConfig, samples_from_image, train};

    #[test]
    fn a_trained_detector_marks_the_cup_cells_of_an_unseen_frame() {
        let mut samples = Vec::new();
        for seed in 0..4 {
            let (data, labels) = lab_scene(10, 8, 8, 0.7 + 0.1 * seed as f32, seed);
            let image = RgbImage::new(80, 64, &data).unwrap();
            samples.extend(samples_from_image(&image, CellSize::square(8), &labels).unwrap());
        }
        let net = train(&samples, &TrainConfig::default()).unwrap().net;
        let mut detector = ObstacleDetector::new(net, CellSize::square(8)).unwrap();
        let (data, labels) = lab_scene(12, 9, 8, 0.85, 42);
        let image = RgbImage::new(96, 72, &data).unwrap();
        let cells = detector.detect(&image).unwrap();
        assert_eq!((cells.cols, cells.rows), (12, 9));
        let wrong = labels
            .iter()
            .zip(&cells.probabilities)
            .filter(|(cup, p)| **cup != (**p >= 0.5))
            .count();
        assert!(wrong <= 2, "{wrong} of {} cells wrong", labels.len());
        assert_eq!(cells.at_pixel(8.5, 0.0), cells.get(1, 0));
        assert_eq!(cells.at_pixel(-1.0, 0.0), None);
        assert_eq!(cells.at_pixel(96.0, 0.0), None);
    }
}

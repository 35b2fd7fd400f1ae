//! Labelled camera frames of varied worlds, for training and checking an obstacle
//! detector: `hal-sim dataset --out DIR --frames N --seed S`.
//!
//! Each frame is a random scene ([`scene`]) rendered by the camera model
//! ([`crate::render_camera_with_mask`]) and written as `frame_NNNN.ppm` (binary P6
//! RGB, the camera's size) with `frame_NNNN.json` ([`CellLabels`]): the image cut
//! into square cells, each 1 when most of its pixels show an object according to
//! the renderer's own object mask, not to colour. The same seed gives the same
//! files, byte for byte.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::DatasetError;
use crate::world::camera::{CameraSide, render_camera_with_mask};
use crate::world::config::World;

mod labels;
mod scene;

pub use labels::{CellLabels, cell_labels};

/// Most frames one run may write.
pub const MAX_FRAMES: u64 = 100_000;
/// Default side of a label cell, pixels.
pub const DEFAULT_CELL_PX: u32 = 16;

/// What to generate.
#[derive(Debug, Clone)]
pub struct DatasetOptions {
    /// Directory for the frames; created if missing, and must hold no frames yet.
    pub out: PathBuf,
    /// Number of frames, 1 to [`MAX_FRAMES`].
    pub frames: u64,
    /// Seed of every random choice and of the sensor noise.
    pub seed: u64,
    /// Side of a label cell, pixels; must divide the image's width and height.
    pub cell_px: u32,
    /// The rover and its camera (size, focal length, mounting); the scene's
    /// objects, ground and light replace the world's own.
    pub world: World,
}

/// What a run wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DatasetSummary {
    /// The directory.
    pub out: PathBuf,
    /// Frames written.
    pub frames: u64,
    /// Image size, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Cell side, pixels.
    pub cell_px: u32,
    /// Cells labelled obstacle, over all frames.
    pub obstacle_cells: u64,
    /// Cells, over all frames.
    pub cells: u64,
}

impl DatasetOptions {
    /// Checks every number; the error names the option and what is allowed.
    pub fn validate(&self) -> Result<(), DatasetError> {
        if !(1..=MAX_FRAMES).contains(&self.frames) {
            return Err(DatasetError::Frames { got: self.frames });
        }
        self.world.validate()?;
        let (w, h) = (self.world.camera.width, self.world.camera.height);
        if self.cell_px == 0 || !w.is_multiple_of(self.cell_px) || !h.is_multiple_of(self.cell_px) {
            return Err(DatasetError::CellPx {
                got: self.cell_px,
                width: w,
                height: h,
            });
        }
        Ok(())
    }
}

/// The stem of frame `index` of `frames`: `frame_0000`, wider only past 10 000
/// frames, so the names sort in frame order.
pub fn frame_stem(index: u64, frames: u64) -> String {
    let digits = frames.saturating_sub(1).max(1).ilog10() as usize + 1;
    format!("frame_{index:0width$}", width = digits.max(4))
}

/// Renders and writes every frame.
pub fn write_dataset(opts: &DatasetOptions) -> Result<DatasetSummary, DatasetError> {
    opts.validate()?;
    prepare_out(&opts.out)?;
    let cam = &opts.world.camera;
    let mut summary = DatasetSummary {
        out: opts.out.clone(),
        frames: 0,
        width: cam.width,
        height: cam.height,
        cell_px: opts.cell_px,
        obstacle_cells: 0,
        cells: 0,
    };
    for index in 0..opts.frames {
        let s = scene::scene(&opts.world, opts.seed, index);
        let (image, mask) =
            render_camera_with_mask(&s.world, &s.truth, CameraSide::Left, s.noise_seed);
        let labels = cell_labels(&mask, opts.cell_px);
        let stem = opts.out.join(frame_stem(index, opts.frames));
        let ppm = stem.with_extension("ppm");
        image
            .write_ppm(&ppm)
            .map_err(|source| DatasetError::Write { path: ppm, source })?;
        let json = stem.with_extension("json");
        write_labels(&json, &labels)
            .map_err(|source| DatasetError::Write { path: json, source })?;
        summary.frames += 1;
        summary.obstacle_cells += labels.labels.iter().map(|&l| u64::from(l)).sum::<u64>();
        summary.cells += labels.labels.len() as u64;
    }
    Ok(summary)
}

/// Creates `out` if missing; refuses a file, or a directory that already holds
/// frames (a smaller run over a larger one would leave a mix).
fn prepare_out(out: &Path) -> Result<(), DatasetError> {
    let err = |source| DatasetError::Out {
        path: out.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(out).map_err(err)?;
    for entry in std::fs::read_dir(out).map_err(err)? {
        let name = entry.map_err(err)?.file_name();
        if name.to_string_lossy().starts_with("frame_") {
            return Err(DatasetError::NotEmpty {
                path: out.join(name),
            });
        }
    }
    Ok(())
}

fn write_labels(path: &Path, labels: &CellLabels) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    serde_json::to_writer(&mut f, labels)?;
    f.write_all(b"\n")?;
    f.flush()
}

#[cfg(test)]
mod tests;

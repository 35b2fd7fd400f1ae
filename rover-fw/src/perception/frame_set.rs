//! A directory of labelled frames, as `hal-sim dataset` writes them, turned into
//! labelled cells for training and evaluation (thesis 6.1.3).
//!
//! Every `frame_*.ppm` (binary P6, [`super::netpbm`]) needs a label file beside it
//! with the same stem:
//!
//! - `frame_NNNN.json`, the form `hal-sim dataset` writes:
//!   `{"width":W,"height":H,"cell_px":C,"cols":W/C,"rows":H/C,"labels":[...]}`
//!   with `cols * rows` entries, row-major from the top left, 1 for an obstacle
//!   and 0 for free ground; or
//! - `frame_NNNN.pgm`, a per-cell mask: a binary PGM (P5) of `cols x rows` pixels,
//!   one per cell, 128 or more for an obstacle. Its cell size is the image's width
//!   over the mask's, unless one is given.
//!
//! When both exist the JSON is used. Each frame's cells keep together
//! ([`LabelledFrame`]), so a training split can keep whole frames apart.

use std::fmt;
use std::io::Read as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::features::{CellSize, RgbImage};
use super::map_file::{MapFileLimits, parse_pgm};
use super::netpbm::{PpmError, read_ppm};
use super::training::{MAX_SAMPLES, Sample, samples_from_image};

/// Most frames one directory may hold.
pub const MAX_FRAMES: usize = 100_000;

/// Largest label file read, bytes.
pub const MAX_LABEL_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// Smallest mask value that marks an obstacle cell in a PGM label file.
pub const MASK_OBSTACLE_FROM: u8 = 128;

/// Why a directory of frames could not be used.
#[derive(Debug)]
#[non_exhaustive]
pub enum FrameSetError {
    /// The directory could not be listed.
    Dir {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The directory holds no `frame_*.ppm`.
    Empty(PathBuf),
    /// More frames or cells than one run takes.
    TooMany {
        /// Frames or cells.
        what: &'static str,
        /// How many there are (at least).
        count: usize,
        /// The most accepted.
        limit: usize,
    },
    /// A frame image could not be read.
    Image(PpmError),
    /// A frame's labels are missing, unreadable or do not fit its image.
    Labels {
        /// The label file (or the frame, when none was found).
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
}

impl fmt::Display for FrameSetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Dir { path, source } => {
                write!(f, "cannot list frames in {}: {source}", path.display())
            }
            Self::Empty(path) => write!(
                f,
                "{} holds no frame_*.ppm (make some with `hal-sim dataset --out DIR`)",
                path.display()
            ),
            Self::TooMany { what, count, limit } => {
                write!(f, "{count} {what} is more than the {limit} one run takes")
            }
            Self::Image(e) => write!(f, "{e}"),
            Self::Labels { path, why } => write!(f, "labels {}: {why}", path.display()),
        }
    }
}

impl std::error::Error for FrameSetError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Dir { source, .. } => Some(source),
            Self::Image(e) => Some(e),
            _ => None,
        }
    }
}

/// The labelled cells of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledFrame {
    /// The frame's file name (`frame_0000.ppm`).
    pub name: String,
    /// One sample per whole cell, row-major from the top left.
    pub samples: Vec<Sample>,
}

impl LabelledFrame {
    /// Cells labelled obstacle.
    pub fn obstacle_cells(&self) -> usize {
        self.samples.iter().filter(|s| s.obstacle).count()
    }
}

/// Every labelled frame of a directory, in file-name order, all cut into one cell
/// size.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSet {
    /// The cell size of every frame.
    pub cell: CellSize,
    /// The frames.
    pub frames: Vec<LabelledFrame>,
}

impl FrameSet {
    /// Cells over all frames.
    pub fn cells(&self) -> usize {
        self.frames.iter().map(|f| f.samples.len()).sum()
    }

    /// Obstacle cells over all frames.
    pub fn obstacle_cells(&self) -> usize {
        self.frames.iter().map(LabelledFrame::obstacle_cells).sum()
    }
}

/// The JSON label file of one frame, as `hal-sim dataset` writes it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelFile {
    width: usize,
    height: usize,
    cell_px: usize,
    cols: usize,
    rows: usize,
    labels: Vec<u8>,
}

/// A frame's label grid, before it is checked against the image.
struct LabelGrid {
    /// Image size the labels were made for, when the file says.
    image: Option<(usize, usize)>,
    /// Cell side the labels were made for, when the file says.
    cell_px: Option<usize>,
    cols: usize,
    rows: usize,
    labels: Vec<bool>,
}

/// Loads every `frame_*.ppm` of `dir` with its labels. `cell_px`, when given, is
/// the cell side every label file must use; otherwise the first frame's sets it
/// and the others must agree.
pub fn load_frame_set(dir: &Path, cell_px: Option<usize>) -> Result<FrameSet, FrameSetError> {
    let paths = frame_paths(dir)?;
    let mut cell = cell_px.map(CellSize::square);
    let mut frames = Vec::with_capacity(paths.len());
    let mut cells = 0;
    for path in &paths {
        let frame = load_frame(path, &mut cell)?;
        cells += frame.samples.len();
        if cells > MAX_SAMPLES {
            return Err(FrameSetError::TooMany {
                what: "labelled cells",
                count: cells,
                limit: MAX_SAMPLES,
            });
        }
        frames.push(frame);
    }
    // At least one frame was loaded, and it set the cell size.
    let cell = cell.expect("a loaded frame fixes the cell size");
    Ok(FrameSet { cell, frames })
}

/// The `frame_*.ppm` files of `dir`, sorted by name.
pub fn frame_paths(dir: &Path) -> Result<Vec<PathBuf>, FrameSetError> {
    let err = |source| FrameSetError::Dir {
        path: dir.to_owned(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(err)? {
        let path = entry.map_err(err)?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("frame_") && name.ends_with(".ppm") {
            if paths.len() == MAX_FRAMES {
                return Err(FrameSetError::TooMany {
                    what: "frames",
                    count: MAX_FRAMES + 1,
                    limit: MAX_FRAMES,
                });
            }
            paths.push(path);
        }
    }
    if paths.is_empty() {
        return Err(FrameSetError::Empty(dir.to_owned()));
    }
    paths.sort();
    Ok(paths)
}

/// Loads one frame and its labels; `cell` is the cell size all frames must share
/// (set from this frame's labels when still `None`).
pub fn load_frame(ppm: &Path, cell: &mut Option<CellSize>) -> Result<LabelledFrame, FrameSetError> {
    let image = read_ppm(ppm).map_err(FrameSetError::Image)?;
    let (label_path, grid) = read_labels(ppm)?;
    let labels_err = |why: String| FrameSetError::Labels {
        path: label_path.clone(),
        why,
    };
    let (w, h) = (image.width, image.height);
    if let Some((lw, lh)) = grid.image
        && (lw, lh) != (w, h)
    {
        return Err(labels_err(format!(
            "made for a {lw}x{lh} image, but {} is {w}x{h}",
            ppm.display()
        )));
    }
    let side = match (*cell, grid.cell_px) {
        (Some(c), Some(px)) if px != c.width_px => {
            return Err(labels_err(format!(
                "cells of {px} px, but the run uses {} px cells",
                c.width_px
            )));
        }
        (Some(c), _) => c.width_px,
        (None, Some(px)) => px,
        // A mask without a cell size: the image's width over the mask's.
        (None, None) => w / grid.cols.max(1),
    };
    let size = CellSize::square(side);
    let fits = size
        .grid_of(w, h)
        .is_ok_and(|grid_size| grid_size == (grid.cols, grid.rows));
    if !fits {
        return Err(labels_err(format!(
            "a {}x{} cell grid does not cut a {w}x{h} image into {side} px cells",
            grid.cols, grid.rows
        )));
    }
    *cell = Some(size);
    let rgb = RgbImage::new(w, h, &image.data).map_err(|e| labels_err(e.to_string()))?;
    let samples =
        samples_from_image(&rgb, size, &grid.labels).map_err(|e| labels_err(e.to_string()))?;
    let name = ppm
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    Ok(LabelledFrame { name, samples })
}

/// Finds and reads the label file beside `ppm`: the JSON, else the PGM mask.
fn read_labels(ppm: &Path) -> Result<(PathBuf, LabelGrid), FrameSetError> {
    let json = ppm.with_extension("json");
    let pgm = ppm.with_extension("pgm");
    let (path, is_json) = if json.is_file() {
        (json, true)
    } else if pgm.is_file() {
        (pgm, false)
    } else {
        return Err(FrameSetError::Labels {
            path: ppm.to_owned(),
            why: "no label file beside it (frame_NNNN.json or frame_NNNN.pgm)".into(),
        });
    };
    let bytes = read_bounded(&path)?;
    let grid = if is_json {
        json_labels(&bytes)
    } else {
        mask_labels(&bytes)
    };
    match grid {
        Ok(grid) => Ok((path, grid)),
        Err(why) => Err(FrameSetError::Labels { path, why }),
    }
}

fn read_bounded(path: &Path) -> Result<Vec<u8>, FrameSetError> {
    let err = |why: String| FrameSetError::Labels {
        path: path.to_owned(),
        why,
    };
    let file = std::fs::File::open(path).map_err(|e| err(e.to_string()))?;
    let mut bytes = Vec::new();
    file.take(MAX_LABEL_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| err(e.to_string()))?;
    if bytes.len() as u64 > MAX_LABEL_FILE_BYTES {
        return Err(err(format!(
            "larger than the {MAX_LABEL_FILE_BYTES} bytes a label file may be"
        )));
    }
    Ok(bytes)
}

/// The labels of a `hal-sim dataset` JSON file.
fn json_labels(bytes: &[u8]) -> Result<LabelGrid, String> {
    let file: LabelFile =
        serde_json::from_slice(bytes).map_err(|e| format!("not a label file: {e}"))?;
    if file.cols.checked_mul(file.rows) != Some(file.labels.len()) {
        return Err(format!(
            "{} labels for cols = {} and rows = {}",
            file.labels.len(),
            file.cols,
            file.rows
        ));
    }
    if let Some(bad) = file.labels.iter().find(|&&l| l > 1) {
        return Err(format!("label {bad} is neither 0 (free) nor 1 (obstacle)"));
    }
    Ok(LabelGrid {
        image: Some((file.width, file.height)),
        cell_px: Some(file.cell_px),
        cols: file.cols,
        rows: file.rows,
        labels: file.labels.iter().map(|&l| l == 1).collect(),
    })
}

/// The labels of a per-cell PGM mask: one pixel per cell.
fn mask_labels(bytes: &[u8]) -> Result<LabelGrid, String> {
    let pgm = parse_pgm(bytes, &MapFileLimits::default()).map_err(|e| e.to_string())?;
    Ok(LabelGrid {
        image: None,
        cell_px: None,
        cols: pgm.width,
        rows: pgm.height,
        labels: pgm
            .pixels
            .iter()
            .map(|&v| v >= MASK_OBSTACLE_FROM)
            .collect(),
    })
}

#[cfg(test)]
mod tests;

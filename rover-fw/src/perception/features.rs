//! The six colour features of an image cell (thesis 6.1.2).
//!
//! The image is split into equal cells of a configurable size; each cell is
//! described by the mean and the standard deviation of its red, green and blue
//! channels, scaled to 0..1 so the network sees inputs of one size. Pixels at the
//! right and bottom edges that do not fill a whole cell are not used.

use std::fmt;

/// Largest image side accepted, pixels (the rover's cameras give 640x480).
pub const MAX_IMAGE_SIDE_PX: usize = 8192;

/// Largest cell side, pixels: keeps the per-cell sums of squares inside `u32`.
pub const MAX_CELL_SIDE_PX: usize = 256;

/// Number of features per cell: mean and standard deviation of R, G and B.
pub const FEATURE_COUNT: usize = 6;

/// Why an image or a cell size was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ImageError {
    /// Width or height is zero or above [`MAX_IMAGE_SIDE_PX`].
    BadSize {
        /// Width given, pixels.
        width: usize,
        /// Height given, pixels.
        height: usize,
    },
    /// The buffer is not `width * height * 3` bytes long.
    BufferLength {
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        actual: usize,
    },
    /// A cell side is zero or above [`MAX_CELL_SIDE_PX`].
    BadCellSize {
        /// Cell width given, pixels.
        width_px: usize,
        /// Cell height given, pixels.
        height_px: usize,
    },
    /// The cell is larger than the image, so no whole cell fits.
    CellLargerThanImage,
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadSize { width, height } => write!(
                f,
                "image size {width}x{height} is outside 1..={MAX_IMAGE_SIDE_PX} pixels a side"
            ),
            Self::BufferLength { expected, actual } => write!(
                f,
                "RGB8 image buffer has {actual} bytes, expected {expected} (width x height x 3)"
            ),
            Self::BadCellSize {
                width_px,
                height_px,
            } => write!(
                f,
                "cell size {width_px}x{height_px} is outside 1..={MAX_CELL_SIDE_PX} pixels a side"
            ),
            Self::CellLargerThanImage => write!(f, "the cell is larger than the image"),
        }
    }
}

impl core::error::Error for ImageError {}

/// A borrowed RGB8 image: row-major, three bytes (R, G, B) per pixel, row 0 on top.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    width: usize,
    height: usize,
    data: &'a [u8],
}

impl<'a> RgbImage<'a> {
    /// Checks the size and the buffer length.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, ImageError> {
        let side_ok = |s: usize| (1..=MAX_IMAGE_SIDE_PX).contains(&s);
        if !side_ok(width) || !side_ok(height) {
            return Err(ImageError::BadSize { width, height });
        }
        let expected = width * height * 3;
        if data.len() != expected {
            return Err(ImageError::BufferLength {
                expected,
                actual: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// All the bytes, row after row (3 per pixel, R G B).
    pub fn pixels(&self) -> &'a [u8] {
        self.data
    }

    /// The bytes of row `row` (3 per pixel).
    fn row(&self, row: usize) -> &'a [u8] {
        let stride = self.width * 3;
        &self.data[row * stride..(row + 1) * stride]
    }
}

/// Size of one image cell, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CellSize {
    /// Cell width, pixels.
    pub width_px: usize,
    /// Cell height, pixels.
    pub height_px: usize,
}

impl CellSize {
    /// A square cell of `side_px` pixels.
    pub const fn square(side_px: usize) -> Self {
        Self {
            width_px: side_px,
            height_px: side_px,
        }
    }

    /// Checks both sides are within 1..=[`MAX_CELL_SIDE_PX`].
    pub fn validate(self) -> Result<Self, ImageError> {
        let ok = |s: usize| (1..=MAX_CELL_SIDE_PX).contains(&s);
        if ok(self.width_px) && ok(self.height_px) {
            Ok(self)
        } else {
            Err(ImageError::BadCellSize {
                width_px: self.width_px,
                height_px: self.height_px,
            })
        }
    }

    /// Whole cells across and down an image of `width` x `height` pixels.
    pub fn grid_of(self, width: usize, height: usize) -> Result<(usize, usize), ImageError> {
        self.validate()?;
        let (cols, rows) = (width / self.width_px, height / self.height_px);
        if cols == 0 || rows == 0 {
            return Err(ImageError::CellLargerThanImage);
        }
        Ok((cols, rows))
    }
}

/// The feature vector of one cell, each value in 0..1: `[mean R, sd R, mean G, sd G,
/// mean B, sd B]` (thesis 6.1.2).
pub type CellFeatures = [f32; FEATURE_COUNT];

/// The features of every whole cell of an image.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureGrid {
    /// Cells across.
    pub cols: usize,
    /// Cells down.
    pub rows: usize,
    /// The cell size used.
    pub cell: CellSize,
    /// Row-major features, row 0 at the top of the image.
    pub features: Vec<CellFeatures>,
}

impl FeatureGrid {
    /// The features of the cell at (`col`, `row`).
    pub fn get(&self, col: usize, row: usize) -> Option<&CellFeatures> {
        if col < self.cols && row < self.rows {
            self.features.get(row * self.cols + col)
        } else {
            None
        }
    }
}

/// How a frame's cell features are expressed before they reach the network.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureMode {
    /// The six features as computed: channel means and spreads over 255.
    #[default]
    Absolute,
    /// The six features over the frame's typical cell: each channel's mean and
    /// spread divided by that channel's median cell mean (mostly ground), halved.
    /// A ground colour of one world can be an obstacle colour of another, so a
    /// cell is judged against its own frame. Measured on hal-sim's held-out
    /// worlds this halved the errors of absolute features (rover-fw README).
    FrameRelative,
}

/// Smallest channel median divided by, so a black frame cannot divide by zero.
const MIN_FRAME_MEDIAN: f32 = 0.02;

impl FeatureMode {
    /// Rewrites the features of one whole frame (every cell of it) in this mode.
    pub fn apply(self, features: &mut [CellFeatures]) {
        if self == Self::Absolute || features.is_empty() {
            return;
        }
        let mut channel = Vec::with_capacity(features.len());
        for c in 0..3 {
            channel.clear();
            channel.extend(features.iter().map(|f| f[2 * c]));
            let mid = channel.len() / 2;
            let (_, median, _) = channel.select_nth_unstable_by(mid, f32::total_cmp);
            let scale = 0.5 / median.max(MIN_FRAME_MEDIAN);
            for f in features.iter_mut() {
                f[2 * c] *= scale;
                f[2 * c + 1] *= scale;
            }
        }
    }
}

/// Per-cell running sums while a band of cell rows is scanned.
#[derive(Clone, Copy, Default)]
struct Sums {
    sum: [u32; 3],
    squares: [u64; 3],
}

/// Computes the six features of every whole cell (thesis 6.1.2) in one pass over
/// the image.
pub fn extract_features(image: &RgbImage<'_>, cell: CellSize) -> Result<FeatureGrid, ImageError> {
    let (cols, rows) = cell.grid_of(image.width(), image.height())?;
    let mut features = Vec::with_capacity(cols * rows);
    let mut sums = vec![Sums::default(); cols];
    let used_width = cols * cell.width_px * 3;
    let pixels = (cell.width_px * cell.height_px) as f32;
    for band in 0..rows {
        sums.fill(Sums::default());
        for row in band * cell.height_px..(band + 1) * cell.height_px {
            let bytes = &image.row(row)[..used_width];
            for (acc, chunk) in sums.iter_mut().zip(bytes.chunks_exact(cell.width_px * 3)) {
                accumulate(acc, chunk);
            }
        }
        features.extend(sums.iter().map(|s| finish(s, pixels)));
    }
    Ok(FeatureGrid {
        cols,
        rows,
        cell,
        features,
    })
}

/// Adds one cell-wide run of pixels to the cell's sums.
fn accumulate(acc: &mut Sums, pixels: &[u8]) {
    // Per-row sums fit u32 easily (256 px x 255^2); the band total may not, so the
    // squares are carried in u64.
    let (mut s, mut q) = ([0u32; 3], [0u32; 3]);
    for px in pixels.chunks_exact(3) {
        for c in 0..3 {
            let v = u32::from(px[c]);
            s[c] += v;
            q[c] += v * v;
        }
    }
    for c in 0..3 {
        acc.sum[c] += s[c];
        acc.squares[c] += u64::from(q[c]);
    }
}

/// Mean and standard deviation per channel, scaled to 0..1.
fn finish(s: &Sums, pixels: f32) -> CellFeatures {
    let mut out = [0.0; FEATURE_COUNT];
    for c in 0..3 {
        let mean = s.sum[c] as f32 / pixels;
        let variance = (s.squares[c] as f32 / pixels - mean * mean).max(0.0);
        out[2 * c] = mean / 255.0;
        out[2 * c + 1] = variance.sqrt() / 255.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image_of(width: usize, height: usize, pixel: impl Fn(usize, usize) -> [u8; 3]) -> Vec<u8> {
        let mut data = Vec::with_capacity(width * height * 3);
        for y in 0..height {
            for x in 0..width {
                data.extend_from_slice(&pixel(x, y));
            }
        }
        data
    }

    #[test]
    fn a_uniform_cell_has_its_colour_as_mean_and_no_spread() {
        let data = image_of(8, 4, |_, _| [255, 51, 0]);
        let image = RgbImage::new(8, 4, &data).unwrap();
        let grid = extract_features(&image, CellSize::square(4)).unwrap();
        assert_eq!((grid.cols, grid.rows), (2, 1));
        let f = grid.get(1, 0).unwrap();
        assert!((f[0] - 1.0).abs() < 1e-6 && (f[2] - 0.2).abs() < 1e-6 && f[4] == 0.0);
        assert!(f[1] == 0.0 && f[3] == 0.0 && f[5] == 0.0);
    }

    #[test]
    fn a_half_black_half_white_cell_has_half_mean_and_half_spread() {
        // Columns alternate 0 and 255: mean 127.5, standard deviation 127.5.
        let data = image_of(4, 4, |x, _| if x % 2 == 0 { [0; 3] } else { [255; 3] });
        let image = RgbImage::new(4, 4, &data).unwrap();
        let grid = extract_features(&image, CellSize::square(4)).unwrap();
        let f = grid.get(0, 0).unwrap();
        for value in f {
            assert!((value - 0.5).abs() < 1e-4, "{f:?}");
        }
    }

    #[test]
    fn each_cell_sees_only_its_own_pixels_and_partial_edge_cells_are_dropped() {
        // 10x7 image, 3x3 cells: 3 across, 2 down; the red channel is the cell index.
        let data = image_of(10, 7, |x, y| [((y / 3) * 3 + x / 3) as u8 * 10, 0, 0]);
        let image = RgbImage::new(10, 7, &data).unwrap();
        let grid = extract_features(&image, CellSize::square(3)).unwrap();
        assert_eq!((grid.cols, grid.rows), (3, 2));
        for row in 0..2 {
            for col in 0..3 {
                let expected = ((row * 3 + col) * 10) as f32 / 255.0;
                let f = grid.get(col, row).unwrap();
                assert!((f[0] - expected).abs() < 1e-6 && f[1] < 1e-6, "{col},{row}");
            }
        }
        assert!(grid.get(3, 0).is_none());
    }

    #[test]
    fn frame_relative_features_divide_by_the_median_cell_of_each_channel() {
        // Five cells: red means 0.2 (three of them, the median), 0.8 and 0.1.
        let mut cells = [
            [0.2, 0.02, 0.5, 0.1, 0.01, 0.0],
            [0.8, 0.04, 0.5, 0.1, 0.01, 0.0],
            [0.2, 0.02, 0.25, 0.1, 0.01, 0.0],
            [0.1, 0.0, 0.5, 0.0, 0.01, 0.0],
            [0.2, 0.02, 1.0, 0.1, 0.01, 0.0],
        ];
        let absolute = cells;
        FeatureMode::Absolute.apply(&mut cells);
        assert_eq!(cells, absolute);
        FeatureMode::FrameRelative.apply(&mut cells);
        let close = |a: f32, b: f32| (a - b).abs() < 1e-6;
        // Red over 0.2, green over 0.5, blue over the 0.02 floor, all halved.
        assert!(close(cells[0][0], 0.5) && close(cells[1][0], 2.0) && close(cells[1][1], 0.1));
        assert!(close(cells[2][2], 0.25) && close(cells[4][2], 1.0) && close(cells[0][3], 0.1));
        assert!(close(cells[0][4], 0.25), "{cells:?}");
        // The same frame twice as bright gives the same relative features.
        let mut bright = absolute.map(|f| f.map(|v| v * 2.0));
        FeatureMode::FrameRelative.apply(&mut bright);
        for (a, b) in bright.iter().zip(&cells).take(4) {
            assert!(
                a.iter().zip(b).take(4).all(|(x, y)| close(*x, *y)),
                "{a:?} {b:?}"
            );
        }
        FeatureMode::FrameRelative.apply(&mut []);
    }

    #[test]
    fn bad_buffers_and_cell_sizes_are_refused_with_what_was_wrong() {
        let data = vec![0u8; 10];
        let cases = [
            (RgbImage::new(2, 2, &data).err(), "10 bytes, expected 12"),
            (RgbImage::new(0, 2, &data).err(), "outside 1..=8192"),
            (RgbImage::new(9000, 1, &data).err(), "outside 1..=8192"),
        ];
        for (err, text) in cases {
            let err = err.expect("must be refused");
            assert!(err.to_string().contains(text), "{err}");
        }
        let data = vec![0u8; 12];
        let image = RgbImage::new(2, 2, &data).unwrap();
        for (cell, err) in [
            (CellSize::square(0), "cell size 0x0"),
            (CellSize::square(300), "cell size 300x300"),
            (CellSize::square(3), "larger than the image"),
        ] {
            let e = extract_features(&image, cell).unwrap_err();
            assert!(e.to_string().contains(err), "{e}");
        }
    }
}

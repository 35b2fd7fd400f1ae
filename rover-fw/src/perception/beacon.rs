//! Finding the orange beacon ball in a camera frame (thesis 7.3: the ball that
//! marks the base, found by colour "similar to that described in Chapter 6").
//!
//! What it assumes: the beacon is a saturated orange (red the largest channel,
//! blue the smallest, the hue between red and yellow; hal-sim's ball is RGB
//! (250, 120, 10)) and nothing else in view is. Sand is too grey (low saturation),
//! a red cup has no hue toward yellow, the sky is blue. The test is on ratios of
//! the channels (saturation and hue), never on absolute levels, so the same ball
//! passes in full sun and in the shade; only pixels too dark for their ratios to
//! mean anything (red under [`BeaconDetectorConfig::min_red_level`]) are refused.
//!
//! How: one pass over the image. Each row is cut into runs of beacon-coloured
//! pixels; a run touching (8-connected) a run of the row above joins its blob
//! (union-find over the runs). The largest blob of at least
//! [`BeaconDetectorConfig::min_area_px`] pixels is the sighting: its centroid,
//! area, bounding box and bearing from the optical axis (pinhole, focal length in
//! pixels). Work is bounded: one colour test per pixel, at most [`MAX_RUNS`] runs a
//! frame (runs beyond are ignored), and the run buffers are kept in the detector and
//! reused, so a frame allocates nothing once the buffers have grown.

use std::fmt;

use super::features::RgbImage;

/// Most runs of beacon-coloured pixels kept per frame. A ball makes one run per
/// image row it covers; the cap only bites on a frame full of orange speckle.
pub const MAX_RUNS: usize = 16_384;

/// The colour test and the smallest blob that counts.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeaconDetectorConfig {
    /// Darkest red level (0-255) a beacon pixel may have: below it the channel
    /// ratios are mostly sensor noise.
    pub min_red_level: u8,
    /// Smallest saturation, `(max - min) / max` of the channels (0-1).
    pub min_saturation: f64,
    /// Hue range, degrees from red toward yellow (orange is about 28).
    pub hue_min_deg: f64,
    /// Upper end of the hue range, degrees (yellow is 60).
    pub hue_max_deg: f64,
    /// Fewest pixels a blob needs to be a sighting (rejects specks).
    pub min_area_px: usize,
}

impl Default for BeaconDetectorConfig {
    /// Accepts hal-sim's ball from its shaded side (about half its lit level, with
    /// sensor noise) to its sunlit side (red clipped at 255); refuses the sand
    /// (saturation about 0.27), the red cups (blue above green) and the sky.
    fn default() -> Self {
        Self {
            min_red_level: 40,
            min_saturation: 0.5,
            hue_min_deg: 12.0,
            hue_max_deg: 45.0,
            min_area_px: 12,
        }
    }
}

/// Why a detector setting was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BeaconDetectorError {
    /// A value is not finite or outside its range.
    Invalid {
        /// The setting.
        key: &'static str,
        /// Its range.
        range: &'static str,
    },
}

impl fmt::Display for BeaconDetectorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Invalid { key, range } => write!(f, "beacon detector {key} must be {range}"),
        }
    }
}

impl core::error::Error for BeaconDetectorError {}

impl BeaconDetectorConfig {
    /// Checks every value (one row per setting).
    pub fn validate(&self) -> Result<(), BeaconDetectorError> {
        let rows: [(&'static str, bool, &'static str); 5] = [
            (
                "min_red_level",
                (1..=250).contains(&self.min_red_level),
                "1..=250",
            ),
            (
                "min_saturation",
                (0.1..=0.95).contains(&self.min_saturation),
                "in 0.1..=0.95",
            ),
            (
                "hue_min_deg",
                (0.0..60.0).contains(&self.hue_min_deg),
                "in 0..60 degrees",
            ),
            (
                "hue_max_deg",
                self.hue_max_deg > self.hue_min_deg && self.hue_max_deg <= 60.0,
                "above hue_min_deg, at most 60 degrees",
            ),
            (
                "min_area_px",
                (1..=100_000).contains(&self.min_area_px),
                "1..=100000 pixels",
            ),
        ];
        match rows.into_iter().find(|(_, ok, _)| !ok) {
            Some((key, _, range)) => Err(BeaconDetectorError::Invalid { key, range }),
            None => Ok(()),
        }
    }
}

/// The ball as one frame shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeaconSighting {
    /// Centroid (column, row), pixels from the image's top-left corner (pixel
    /// (i, j)'s centre is (i + 0.5, j + 0.5)).
    pub centre_px: (f64, f64),
    /// Pixels in the blob.
    pub area_px: usize,
    /// The blob's share of the image's pixels (0-1).
    pub fill_share: f64,
    /// Horizontal angle from the optical axis to the centroid, radians, positive to
    /// the left (CCW, as the pan): `atan((width / 2 - column) / focal)`.
    pub bearing_rad: f64,
    /// The blob's bounding-box width as a share of the image width (0-1).
    pub width_share: f64,
    /// The blob's bounding-box height as a share of the image height (0-1).
    pub height_share: f64,
    /// The blob reaches an image edge, so the ball is cut and its centroid and
    /// size are biased toward the inside of the image.
    pub touches_border: bool,
    /// The blob's bounding box, pixels.
    pub bounds_px: PixelBounds,
}

/// A box of whole pixels: columns `left..right`, rows `top..bottom`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelBounds {
    /// First column.
    pub left: usize,
    /// First row.
    pub top: usize,
    /// One past the last column.
    pub right: usize,
    /// One past the last row.
    pub bottom: usize,
}

impl PixelBounds {
    /// The box reaches the left or right edge of an image `width` pixels wide.
    pub fn cut_left_or_right(&self, width: usize) -> bool {
        self.left == 0 || self.right >= width
    }

    /// The box reaches the top or bottom edge of an image `height` pixels high.
    pub fn cut_top_or_bottom(&self, height: usize) -> bool {
        self.top == 0 || self.bottom >= height
    }
}

/// One run of beacon-coloured pixels, `start..end` on `row`.
#[derive(Debug, Clone, Copy)]
struct Run {
    row: u32,
    start: u32,
    end: u32,
    /// Union-find parent (a run index).
    parent: u32,
}

/// Sums over a blob's runs.
#[derive(Debug, Clone, Copy)]
struct Blob {
    area: u64,
    sum_col: u64,
    sum_row: u64,
    min_col: u32,
    max_col: u32,
    min_row: u32,
    max_row: u32,
}

impl Blob {
    const EMPTY: Blob = Blob {
        area: 0,
        sum_col: 0,
        sum_row: 0,
        min_col: u32::MAX,
        max_col: 0,
        min_row: u32::MAX,
        max_row: 0,
    };

    fn add(&mut self, run: &Run) {
        let n = u64::from(run.end - run.start);
        self.area += n;
        // Sum of start..end = n (start + end - 1) / 2; kept doubled to stay exact.
        self.sum_col += n * u64::from(run.start + run.end - 1);
        self.sum_row += n * u64::from(run.row);
        self.min_col = self.min_col.min(run.start);
        self.max_col = self.max_col.max(run.end - 1);
        self.min_row = self.min_row.min(run.row);
        self.max_row = self.max_row.max(run.row);
    }
}

/// The colour test in integer form: thresholds scaled by 256.
#[derive(Debug, Clone, Copy)]
struct ColourTest {
    min_red: u32,
    saturation_q8: u32,
    hue_min_q8: u32,
    hue_max_q8: u32,
}

impl ColourTest {
    fn new(c: &BeaconDetectorConfig) -> Self {
        // Validated ranges keep every product below 2^32: 255 * 256 at most.
        let q8 = |v: f64| (v * 256.0).round() as u32;
        Self {
            min_red: u32::from(c.min_red_level),
            saturation_q8: q8(c.min_saturation),
            hue_min_q8: q8(c.hue_min_deg / 60.0),
            hue_max_q8: q8(c.hue_max_deg / 60.0),
        }
    }

    /// Red the largest channel and blue the smallest, so the HSV saturation is
    /// `(r - b) / r` and the hue `60 (g - b) / (r - b)` degrees.
    #[inline]
    fn matches(&self, r: u32, g: u32, b: u32) -> bool {
        if r < self.min_red || g > r || b > g {
            return false;
        }
        let (chroma, toward_yellow) = ((r - b) * 256, (g - b) * 256);
        chroma >= self.saturation_q8 * r
            && toward_yellow >= self.hue_min_q8 * (r - b)
            && toward_yellow <= self.hue_max_q8 * (r - b)
    }
}

/// Finds the beacon ball in frames of one camera; keeps its buffers between frames.
#[derive(Debug, Clone)]
pub struct BeaconDetector {
    config: BeaconDetectorConfig,
    test: ColourTest,
    focal_px: f64,
    runs: Vec<Run>,
    blobs: Vec<Blob>,
}

impl BeaconDetector {
    /// A detector for a camera of focal length `focal_px` (pixels).
    pub fn new(config: BeaconDetectorConfig, focal_px: f64) -> Result<Self, BeaconDetectorError> {
        config.validate()?;
        if !(focal_px.is_finite() && focal_px > 0.0 && focal_px < 1e6) {
            return Err(BeaconDetectorError::Invalid {
                key: "focal_px",
                range: "in (0, 1e6) pixels",
            });
        }
        Ok(Self {
            config,
            test: ColourTest::new(&config),
            focal_px,
            runs: Vec::with_capacity(1024),
            blobs: Vec::with_capacity(1024),
        })
    }

    /// The settings in use.
    pub fn config(&self) -> &BeaconDetectorConfig {
        &self.config
    }

    /// Whether one pixel has the beacon's colour.
    pub fn is_beacon_colour(&self, [r, g, b]: [u8; 3]) -> bool {
        self.test.matches(u32::from(r), u32::from(g), u32::from(b))
    }

    /// The largest beacon-coloured blob in `image`, or `None` when no blob has
    /// [`BeaconDetectorConfig::min_area_px`] pixels.
    pub fn find(&mut self, image: &RgbImage<'_>) -> Option<BeaconSighting> {
        self.collect_runs(image);
        let best = self.largest_blob()?;
        if best.area < self.config.min_area_px as u64 {
            return None;
        }
        let (w, h) = (image.width() as f64, image.height() as f64);
        let area = best.area as f64;
        let col = best.sum_col as f64 / (2.0 * area) + 0.5;
        let row = best.sum_row as f64 / area + 0.5;
        let bounds_px = PixelBounds {
            left: best.min_col as usize,
            top: best.min_row as usize,
            right: best.max_col as usize + 1,
            bottom: best.max_row as usize + 1,
        };
        let touches_border = bounds_px.cut_left_or_right(image.width())
            || bounds_px.cut_top_or_bottom(image.height());
        Some(BeaconSighting {
            centre_px: (col, row),
            area_px: best.area as usize,
            fill_share: area / (w * h),
            bearing_rad: ((w / 2.0 - col) / self.focal_px).atan(),
            width_share: f64::from(best.max_col - best.min_col + 1) / w,
            height_share: f64::from(best.max_row - best.min_row + 1) / h,
            touches_border,
            bounds_px,
        })
    }

    /// The single pass: runs per row, joined to the touching runs of the row above.
    fn collect_runs(&mut self, image: &RgbImage<'_>) {
        self.runs.clear();
        let width = image.width();
        let mut above = 0..0;
        for (row, bytes) in image.pixels().chunks_exact(width * 3).enumerate() {
            let first = self.runs.len();
            let mut start = None;
            for (col, px) in bytes.chunks_exact(3).enumerate() {
                let hit = self
                    .test
                    .matches(u32::from(px[0]), u32::from(px[1]), u32::from(px[2]));
                match (hit, start) {
                    (true, None) => start = Some(col),
                    (false, Some(s)) => {
                        self.push_run(row, s, col);
                        start = None;
                    }
                    _ => {}
                }
            }
            if let Some(s) = start {
                self.push_run(row, s, width);
            }
            self.join_rows(above.clone(), first..self.runs.len());
            above = first..self.runs.len();
        }
    }

    fn push_run(&mut self, row: usize, start: usize, end: usize) {
        if self.runs.len() < MAX_RUNS {
            // Image sides are at most 8192, so these fit u32.
            let index = self.runs.len() as u32;
            self.runs.push(Run {
                row: row as u32,
                start: start as u32,
                end: end as u32,
                parent: index,
            });
        }
    }

    /// Joins each run of `current` to the runs of `above` it touches, corners
    /// included; both lists are in column order, so one merge-like walk does it.
    fn join_rows(&mut self, above: std::ops::Range<usize>, current: std::ops::Range<usize>) {
        let mut first_above = above.start;
        for i in current {
            let (start, end) = (self.runs[i].start, self.runs[i].end);
            while first_above < above.end && self.runs[first_above].end < start {
                first_above += 1;
            }
            let mut j = first_above;
            while j < above.end && self.runs[j].start <= end {
                self.union(i, j);
                j += 1;
            }
        }
    }

    fn find_root(&mut self, mut i: usize) -> usize {
        while self.runs[i].parent as usize != i {
            let grand = self.runs[self.runs[i].parent as usize].parent;
            self.runs[i].parent = grand; // path halving
            i = grand as usize;
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find_root(a), self.find_root(b));
        let (keep, join) = if ra < rb { (ra, rb) } else { (rb, ra) };
        self.runs[join].parent = keep as u32;
    }

    fn largest_blob(&mut self) -> Option<Blob> {
        self.blobs.clear();
        self.blobs.resize(self.runs.len(), Blob::EMPTY);
        for i in 0..self.runs.len() {
            let root = self.find_root(i);
            let run = self.runs[i];
            self.blobs[root].add(&run);
        }
        self.blobs.iter().copied().max_by_key(|b| b.area)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAND: [u8; 3] = [150, 135, 110];
    const BALL: [u8; 3] = [250, 120, 10];

    /// A `width` x `height` frame of `background` with `paint` deciding each pixel.
    fn frame(
        width: usize,
        height: usize,
        background: [u8; 3],
        paint: impl Fn(usize, usize) -> Option<[u8; 3]>,
    ) -> Vec<u8> {
        let mut data = Vec::with_capacity(width * height * 3);
        for row in 0..height {
            for col in 0..width {
                data.extend(paint(col, row).unwrap_or(background));
            }
        }
        data
    }

    fn disc(
        cx: f64,
        cy: f64,
        radius: f64,
        colour: [u8; 3],
    ) -> impl Fn(usize, usize) -> Option<[u8; 3]> {
        move |col, row| {
            let (dx, dy) = (col as f64 + 0.5 - cx, row as f64 + 0.5 - cy);
            (dx * dx + dy * dy <= radius * radius).then_some(colour)
        }
    }

    fn detector() -> BeaconDetector {
        BeaconDetector::new(BeaconDetectorConfig::default(), 500.0).unwrap()
    }

    #[test]
    fn a_disc_of_ball_orange_is_found_at_its_centre_with_its_size() {
        let data = frame(640, 480, SAND, disc(400.0, 200.0, 30.0, BALL));
        let image = RgbImage::new(640, 480, &data).unwrap();
        let s = detector().find(&image).expect("the disc");
        assert!((s.centre_px.0 - 400.0).abs() < 0.2 && (s.centre_px.1 - 200.0).abs() < 0.2);
        let expected_area = std::f64::consts::PI * 30.0 * 30.0;
        assert!(
            (s.area_px as f64 - expected_area).abs() < 0.03 * expected_area,
            "{s:?}"
        );
        assert!((s.fill_share - s.area_px as f64 / (640.0 * 480.0)).abs() < 1e-12);
        assert!((s.width_share - 60.0 / 640.0).abs() < 1.5 / 640.0, "{s:?}");
        assert!((s.height_share - 60.0 / 480.0).abs() < 1.5 / 480.0, "{s:?}");
        // 80 px right of the centre at f = 500: atan(80 / 500) to the right (negative).
        assert!(
            (s.bearing_rad + (80.0f64 / 500.0).atan()).abs() < 1e-3,
            "{s:?}"
        );
        assert!(!s.touches_border);
        let b = s.bounds_px;
        assert_eq!((b.left, b.top, b.right, b.bottom), (370, 170, 430, 230));
    }

    #[test]
    fn the_same_ball_in_shade_and_in_clipped_sunlight_passes_the_colour_test() {
        let d = detector();
        for k in [0.45, 0.6, 0.8, 1.0] {
            let dim = BALL.map(|c| (f64::from(c) * k).round() as u8);
            assert!(
                d.is_beacon_colour(dim),
                "ball at {k} of full light: {dim:?}"
            );
        }
        // Sunlit beyond full scale: red clips at 255, green keeps rising.
        assert!(d.is_beacon_colour([255, 138, 12]));
        assert!(d.is_beacon_colour([255, 150, 20]));
    }

    #[test]
    fn sand_sky_red_cups_and_dark_pixels_are_not_the_beacon() {
        let d = detector();
        for not_ball in [
            SAND,
            [113, 101, 83], // sand in shade
            [190, 170, 140],
            [170, 195, 235], // sky
            [200, 20, 25],   // a red cup
            [150, 30, 10],   // a red cup, noisy: hue 3 degrees
            [30, 14, 1],     // the ball far in the dark: below min_red_level
            [250, 240, 10],  // yellow, hue 55 degrees
            [0, 0, 0],
            [255, 255, 255],
        ] {
            assert!(!d.is_beacon_colour(not_ball), "{not_ball:?}");
        }
    }

    #[test]
    fn the_largest_of_two_blobs_wins_and_specks_are_ignored() {
        let big = disc(100.0, 100.0, 20.0, BALL);
        let small = disc(500.0, 300.0, 8.0, BALL);
        let data = frame(640, 480, SAND, |c, r| big(c, r).or_else(|| small(c, r)));
        let image = RgbImage::new(640, 480, &data).unwrap();
        let s = detector().find(&image).unwrap();
        assert!((s.centre_px.0 - 100.0).abs() < 0.2 && (s.centre_px.1 - 100.0).abs() < 0.2);

        // Scattered single orange pixels: none is a blob of min_area_px.
        let specks = frame(640, 480, SAND, |c, r| {
            ((c * 7 + r * 13) % 97 == 0).then_some(BALL)
        });
        let image = RgbImage::new(640, 480, &specks).unwrap();
        assert_eq!(detector().find(&image), None);
    }

    #[test]
    fn a_u_whose_arms_meet_only_at_the_bottom_is_one_blob() {
        // The lower half of a ring: two arms, one run each per row, that only the
        // bottom rows join; the run there touches both arms above it.
        let u = |c: usize, r: usize| {
            let (dx, dy) = (c as f64 + 0.5 - 320.0, r as f64 + 0.5 - 240.0);
            (dy > 0.0 && (20.0..=40.0).contains(&dx.hypot(dy))).then_some(BALL)
        };
        // A disc larger than either arm (about 940 px), smaller than the U (1885).
        let solid = disc(80.0, 80.0, 20.0, BALL);
        let data = frame(640, 480, SAND, |c, r| u(c, r).or_else(|| solid(c, r)));
        let image = RgbImage::new(640, 480, &data).unwrap();
        let s = detector().find(&image).unwrap();
        let half_ring = std::f64::consts::PI * (40.0 * 40.0 - 20.0 * 20.0) / 2.0;
        assert!(
            (s.area_px as f64 - half_ring).abs() < 0.03 * half_ring,
            "{s:?}"
        );
        assert!((s.centre_px.0 - 320.0).abs() < 0.5, "{s:?}");
    }

    #[test]
    fn diagonal_neighbours_join_the_same_blob() {
        // A one-pixel-wide diagonal line: every run touches the one above at a corner.
        let data = frame(64, 64, SAND, |c, r| (c == r).then_some(BALL));
        let image = RgbImage::new(64, 64, &data).unwrap();
        let s = detector().find(&image).unwrap();
        assert_eq!(s.area_px, 64);
        assert!(s.touches_border);
        assert!((s.width_share - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_ball_cut_by_the_image_edge_says_so() {
        let data = frame(320, 240, SAND, disc(-5.0, 120.0, 30.0, BALL));
        let image = RgbImage::new(320, 240, &data).unwrap();
        let s = detector().find(&image).unwrap();
        assert!(s.touches_border);
        // 25 of the disc's 60 columns are inside the image; its tallest is the
        // chord at column 0's centre, 2 sqrt(30^2 - 5.5^2) = 59 rows.
        let (width_px, height_px) = (s.width_share * 320.0, s.height_share * 240.0);
        assert!(
            (width_px - 25.0).abs() <= 1.0 && (height_px - 59.0).abs() <= 1.0,
            "{s:?}"
        );
    }

    #[test]
    fn a_frame_without_orange_has_no_sighting() {
        let data = frame(640, 480, SAND, |c, r| {
            ((c / 8 + r / 8) % 2 == 0).then_some([90, 80, 70])
        });
        let image = RgbImage::new(640, 480, &data).unwrap();
        assert_eq!(detector().find(&image), None);
    }

    #[test]
    fn a_frame_of_orange_speckle_keeps_to_the_run_cap() {
        // Every other pixel orange: 320 runs a row, 153600 in all, far over the cap.
        let data = frame(640, 480, SAND, |c, _| (c % 2 == 0).then_some(BALL));
        let image = RgbImage::new(640, 480, &data).unwrap();
        let mut d = detector();
        let s = d.find(&image).unwrap();
        assert_eq!(d.runs.len(), MAX_RUNS);
        // Each even column is its own blob; the cap stops in row 51 after 64 of its
        // 320 runs, so the first columns have 52 pixels and the rest 51.
        assert_eq!(s.area_px, MAX_RUNS.div_ceil(320));
    }

    #[test]
    fn settings_out_of_range_are_refused_by_name() {
        let bad = BeaconDetectorConfig {
            hue_max_deg: 10.0,
            ..BeaconDetectorConfig::default()
        };
        assert_eq!(
            BeaconDetector::new(bad, 500.0).unwrap_err().to_string(),
            "beacon detector hue_max_deg must be above hue_min_deg, at most 60 degrees"
        );
        let nan = BeaconDetectorConfig {
            min_saturation: f64::NAN,
            ..BeaconDetectorConfig::default()
        };
        assert!(nan.validate().is_err());
        assert_eq!(
            BeaconDetector::new(BeaconDetectorConfig::default(), 0.0)
                .unwrap_err()
                .to_string(),
            "beacon detector focal_px must be in (0, 1e6) pixels"
        );
    }
}

//! The grid the planner searches: a dense window of the map with the safety margin
//! applied (thesis 6.2.1: obstacles enlarged by a number of cells, because the
//! planner treats the rover as a point).
//!
//! Every cell is free, unknown, margin or obstacle; a cell is margin when an
//! obstacle cell's centre lies within `margin_cells` (Euclidean) of its own. The
//! distance to the nearest obstacle comes from an exact Euclidean distance
//! transform (Felzenszwalb and Huttenlocher's two 1-D passes), so the margin, the
//! slow zone of the speed schedule and a path's closest approach all use one
//! distance. Outside the window counts as blocked.

use std::fmt;

use crate::nav::Point;
use crate::perception::grid_map::{CellIndex, GridMap};

/// Largest window side, cells.
pub const MAX_SIDE_CELLS: usize = 8192;

/// Largest window, cells.
pub const MAX_CELLS: usize = 16 * 1024 * 1024;

/// What a map cell is to the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CellClass {
    /// Known and no obstacle near.
    Free,
    /// Never observed (the rover may plan through it but stops before it).
    Unknown,
    /// Within the safety margin of an obstacle.
    Margin,
    /// An obstacle.
    Obstacle,
}

/// What a source map says of one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Occupancy {
    /// Known free.
    Free,
    /// Never observed.
    Unknown,
    /// An obstacle.
    Obstacle,
}

/// Why a planning grid could not be built.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PlanGridError {
    /// The window is empty or larger than [`MAX_SIDE_CELLS`] / [`MAX_CELLS`].
    Size {
        /// Width asked for, cells.
        width: usize,
        /// Height asked for, cells.
        height: usize,
    },
    /// The occupancy slice does not have `width * height` entries.
    Length {
        /// Entries expected.
        expected: usize,
        /// Entries given.
        actual: usize,
    },
    /// Resolution or origin not finite and positive.
    Geometry,
}

impl fmt::Display for PlanGridError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Size { width, height } => write!(
                f,
                "planning window {width}x{height} cells is outside 1..={MAX_SIDE_CELLS} a side or {MAX_CELLS} in all"
            ),
            Self::Length { expected, actual } => {
                write!(f, "occupancy has {actual} cells, expected {expected}")
            }
            Self::Geometry => write!(
                f,
                "planning grid resolution must be positive and origin finite"
            ),
        }
    }
}

impl core::error::Error for PlanGridError {}

/// A dense planning window with the margin applied.
#[derive(Debug, Clone)]
pub struct PlanGrid {
    width: usize,
    height: usize,
    resolution_m: f64,
    origin: Point,
    margin_cells: u32,
    classes: Vec<CellClass>,
    /// Squared distance from each cell's centre to the nearest obstacle cell's,
    /// cells ([`NO_OBSTACLE`] when the window has none).
    squared: Vec<u32>,
    /// Per cell: -1 when obstacle or margin, else the free radius of any point in
    /// it, cells (see [`PlanGrid::free_radius_m`]), without the window edge.
    stride: Vec<f32>,
    has_obstacle: bool,
    inv_resolution: f64,
}

impl PlanGrid {
    /// A grid of `width` x `height` cells of `resolution_m`, cell (0, 0)'s lower-left
    /// corner at `origin`, from row-major `occupancy` (row 0 lowest y), with a
    /// safety margin of `margin_cells`.
    pub fn from_occupancy(
        width: usize,
        height: usize,
        resolution_m: f64,
        origin: Point,
        occupancy: &[Occupancy],
        margin_cells: u32,
    ) -> Result<Self, PlanGridError> {
        let side_ok = |s: usize| (1..=MAX_SIDE_CELLS).contains(&s);
        if !side_ok(width) || !side_ok(height) || width * height > MAX_CELLS {
            return Err(PlanGridError::Size { width, height });
        }
        if occupancy.len() != width * height {
            return Err(PlanGridError::Length {
                expected: width * height,
                actual: occupancy.len(),
            });
        }
        let geometry_ok = resolution_m.is_finite()
            && resolution_m > 0.0
            && origin.x.is_finite()
            && origin.y.is_finite();
        if !geometry_ok {
            return Err(PlanGridError::Geometry);
        }
        let squared = distance_transform(width, height, occupancy);
        let margin2 = u64::from(margin_cells).pow(2);
        let has_obstacle = occupancy.contains(&Occupancy::Obstacle);
        let reach_offset = margin_cells as f32 + std::f32::consts::SQRT_2;
        let cells = width * height;
        let mut classes = vec![CellClass::Free; cells];
        let mut stride = vec![0.0f32; cells];
        let cells = classes.iter_mut().zip(&mut stride);
        for ((class, free), (o, &d2)) in cells.zip(occupancy.iter().zip(&squared)) {
            *class = match o {
                Occupancy::Obstacle => CellClass::Obstacle,
                _ if d2 != NO_OBSTACLE && u64::from(d2) <= margin2 => CellClass::Margin,
                Occupancy::Free => CellClass::Free,
                Occupancy::Unknown => CellClass::Unknown,
            };
            *free = match class {
                CellClass::Obstacle | CellClass::Margin => -1.0,
                _ if !has_obstacle => f32::MAX,
                _ => ((d2 as f32).sqrt() - reach_offset).max(0.0),
            };
        }
        Ok(Self {
            width,
            height,
            resolution_m,
            origin,
            margin_cells,
            classes,
            squared,
            stride,
            has_obstacle,
            inv_resolution: 1.0 / resolution_m,
        })
    }

    /// The `width` x `height` window of `map` from cell `min`, with the map's
    /// obstacle threshold and safety margin.
    pub fn from_map(
        map: &GridMap,
        min: CellIndex,
        width: usize,
        height: usize,
    ) -> Result<Self, PlanGridError> {
        if width == 0 || height == 0 || width > MAX_SIDE_CELLS || height > MAX_SIDE_CELLS {
            return Err(PlanGridError::Size { width, height });
        }
        let threshold = map.config().obstacle_threshold;
        let occupancy: Vec<Occupancy> = map
            .window(min, width, height)
            .into_iter()
            .map(|p| match p {
                None => Occupancy::Unknown,
                Some(p) if p >= threshold => Occupancy::Obstacle,
                Some(_) => Occupancy::Free,
            })
            .collect();
        let r = map.resolution_m();
        let origin = Point::new(
            map.origin().x + f64::from(min.x) * r,
            map.origin().y + f64::from(min.y) * r,
        );
        Self::from_occupancy(
            width,
            height,
            r,
            origin,
            &occupancy,
            map.config().margin_cells,
        )
    }

    /// The window of `map` holding both `a` and `b` with `pad_m` to spare all round.
    pub fn around(map: &GridMap, a: Point, b: Point, pad_m: f64) -> Result<Self, PlanGridError> {
        let pad = if pad_m.is_finite() {
            pad_m.max(0.0)
        } else {
            0.0
        };
        let lo = Point::new(a.x.min(b.x) - pad, a.y.min(b.y) - pad);
        let hi = Point::new(a.x.max(b.x) + pad, a.y.max(b.y) + pad);
        let (Some(c0), Some(c1)) = (map.cell_of(lo), map.cell_of(hi)) else {
            return Err(PlanGridError::Geometry);
        };
        let width = (i64::from(c1.x) - i64::from(c0.x) + 1) as usize;
        let height = (i64::from(c1.y) - i64::from(c0.y) + 1) as usize;
        Self::from_map(map, c0, width, height)
    }

    /// Width, cells.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, cells.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Cell side, metres.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// Lower-left corner of cell (0, 0).
    pub fn origin(&self) -> Point {
        self.origin
    }

    /// The safety margin, cells.
    pub fn margin_cells(&self) -> u32 {
        self.margin_cells
    }

    /// The cell holding `p`, `None` outside the window.
    pub fn cell_of(&self, p: Point) -> Option<(usize, usize)> {
        let fx = (p.x - self.origin.x) / self.resolution_m;
        let fy = (p.y - self.origin.y) / self.resolution_m;
        // NaN fails the comparisons.
        let inside = fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64;
        inside.then_some((fx as usize, fy as usize))
    }

    /// Centre of cell (`x`, `y`).
    pub fn cell_centre(&self, x: usize, y: usize) -> Point {
        Point::new(
            self.origin.x + (x as f64 + 0.5) * self.resolution_m,
            self.origin.y + (y as f64 + 0.5) * self.resolution_m,
        )
    }

    /// Class of cell (`x`, `y`), `None` outside the window.
    pub fn class(&self, x: usize, y: usize) -> Option<CellClass> {
        (x < self.width && y < self.height).then(|| self.classes[y * self.width + x])
    }

    /// Row `y` of cell classes, from x = 0 (empty past the last row).
    pub(crate) fn row_classes(&self, y: usize) -> &[CellClass] {
        self.classes
            .get(y * self.width..(y + 1) * self.width)
            .unwrap_or(&[])
    }

    /// Class of the cell holding `p`, `None` outside the window.
    pub fn class_at(&self, p: Point) -> Option<CellClass> {
        self.cell_of(p)
            .map(|(x, y)| self.classes[y * self.width + x])
    }

    /// Whether cell (`x`, `y`) is an obstacle, margin or outside the window.
    pub fn is_blocked(&self, x: usize, y: usize) -> bool {
        !matches!(self.class(x, y), Some(CellClass::Free | CellClass::Unknown))
    }

    /// Whether a point may be driven over: free, or unknown when `unknown_ok`.
    pub fn passable_at(&self, p: Point, unknown_ok: bool) -> bool {
        match self.class_at(p) {
            Some(CellClass::Free) => true,
            Some(CellClass::Unknown) => unknown_ok,
            _ => false,
        }
    }

    /// Radius around `p`, metres, inside which every point lies in the window on a
    /// cell that is neither obstacle nor margin (unknown cells count as passable);
    /// 0 when nothing can be promised. Lines and curves stride by it where the map
    /// is open.
    ///
    /// Why it holds: the distance D to the nearest obstacle centre changes by at most
    /// the distance moved, and a point and its cell's centre are at most sqrt(2)/2
    /// cells apart; so every point within `D - margin - sqrt(2)` cells of `p` is in a
    /// cell whose D exceeds the margin.
    pub fn free_radius_m(&self, p: Point) -> f64 {
        match self.probe(p, true) {
            Some(cells) => cells * self.resolution_m,
            None => 0.0,
        }
    }

    /// `None` when `p` is outside, on an obstacle or margin cell, or (unless
    /// `unknown_ok`) on an unknown cell; else its free radius in cells (0 when
    /// `!unknown_ok`, as the radius does not look at unknown cells).
    #[inline]
    fn probe(&self, p: Point, unknown_ok: bool) -> Option<f64> {
        let fx = (p.x - self.origin.x) * self.inv_resolution;
        let fy = (p.y - self.origin.y) * self.inv_resolution;
        let (w, h) = (self.width as f64, self.height as f64);
        if !(fx >= 0.0 && fy >= 0.0 && fx < w && fy < h) {
            return None;
        }
        let i = fy as usize * self.width + fx as usize;
        let stride = self.stride[i];
        if stride < 0.0 {
            return None;
        }
        if !unknown_ok {
            return (self.classes[i] == CellClass::Free).then_some(0.0);
        }
        let edge = fx.min(fy).min(w - fx).min(h - fy);
        Some(f64::from(stride).min(edge))
    }

    /// How far along the curve `at(t)`, t in 0..=1, the points are verified
    /// passable: 1 when all of it is, else the last t checked before a blocked point.
    /// `speed_bound_m` must bound `|d at / dt|`. Where the map is open the check
    /// strides by the free radius (exact: every point within it is passable);
    /// elsewhere it samples every `step_m`.
    pub fn trace(
        &self,
        at: impl Fn(f64) -> Point,
        speed_bound_m: f64,
        step_m: f64,
        unknown_ok: bool,
    ) -> f64 {
        self.trace_padded(at, speed_bound_m, step_m, 0.0, unknown_ok)
    }

    /// As [`PlanGrid::trace`], and where the free radius is under `pad_m`, the four
    /// points `pad_m` away along the axes must be passable too: a curve so checked
    /// keeps about `pad_m` from blocked cells between its samples.
    pub fn trace_padded(
        &self,
        at: impl Fn(f64) -> Point,
        speed_bound_m: f64,
        step_m: f64,
        pad_m: f64,
        unknown_ok: bool,
    ) -> f64 {
        let step_cells = step_m * self.inv_resolution;
        let pad_cells = pad_m * self.inv_resolution;
        let dt_per_cell = if speed_bound_m > 0.0 {
            self.resolution_m / speed_bound_m
        } else {
            f64::INFINITY
        };
        let mut t = 0.0;
        let mut verified = 0.0;
        loop {
            let p = at(t);
            let Some(free) = self.probe(p, unknown_ok) else {
                return verified;
            };
            if free < pad_cells {
                let around = [(pad_m, 0.0), (-pad_m, 0.0), (0.0, pad_m), (0.0, -pad_m)];
                let padded = around.iter().all(|&(dx, dy)| {
                    self.probe(Point::new(p.x + dx, p.y + dy), unknown_ok)
                        .is_some()
                });
                if !padded {
                    return verified;
                }
            }
            if t >= 1.0 {
                return 1.0;
            }
            verified = t;
            t = (t + free.max(step_cells) * dt_per_cell).min(1.0);
        }
    }

    /// Whether the straight line from `a` to `b` is passable (see [`PlanGrid::trace`]).
    pub fn line_passable(&self, a: Point, b: Point, step_m: f64, unknown_ok: bool) -> bool {
        self.line_free_fraction(a, b, step_m, unknown_ok) >= 1.0
    }

    /// How far from `a` towards `b` the straight line is verified passable, as a
    /// fraction of the way (see [`PlanGrid::trace`]).
    pub fn line_free_fraction(&self, a: Point, b: Point, step_m: f64, unknown_ok: bool) -> f64 {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let at = |t: f64| Point::new(a.x + dx * t, a.y + dy * t);
        self.trace(at, (dx * dx + dy * dy).sqrt(), step_m, unknown_ok)
    }

    /// Distance from the centre of the cell holding `p` to the nearest obstacle
    /// cell's, metres; `None` outside the window or when the window has no obstacle.
    pub fn clearance_at(&self, p: Point) -> Option<f64> {
        if !self.has_obstacle {
            return None;
        }
        let (x, y) = self.cell_of(p)?;
        Some(f64::from(self.squared[y * self.width + x]).sqrt() * self.resolution_m)
    }
}

/// Squared distance of [`distance_transform`] where the window has no obstacle.
const NO_OBSTACLE: u32 = u32::MAX;

/// Squared distance in cells from each cell to the nearest obstacle cell
/// ([`NO_OBSTACLE`] when there is none): exact (Felzenszwalb and Huttenlocher).
/// Down the columns the nearest obstacle is found by a sweep each way, a whole row
/// at a time (so memory is read in order and the loop vectorises); along the rows by
/// the lower envelope of parabolas. Sides are at most [`MAX_SIDE_CELLS`], so every
/// square fits a `u32`.
fn distance_transform(width: usize, height: usize, occupancy: &[Occupancy]) -> Vec<u32> {
    // Vertical distance to the nearest obstacle in the column, cells; `FAR` when the
    // column has none (FAR squared stays under u32::MAX, twice it under u64::MAX).
    const FAR: u32 = 1 << 15;
    let mut squared = vec![FAR; width * height];
    let mut above = vec![FAR; width];
    for (row, cells) in squared
        .chunks_exact_mut(width)
        .zip(occupancy.chunks_exact(width))
    {
        for ((v, a), c) in row.iter_mut().zip(above.iter_mut()).zip(cells) {
            *v = if *c == Occupancy::Obstacle {
                0
            } else {
                (*a + 1).min(FAR)
            };
            *a = *v;
        }
    }
    for y in (0..height.saturating_sub(1)).rev() {
        let (lower, upper) = squared.split_at_mut((y + 1) * width);
        let row = &mut lower[y * width..];
        for (v, u) in row.iter_mut().zip(&upper[..width]) {
            *v = (*v).min(*u + 1);
        }
    }
    // Along the rows, in place: each row is copied out first.
    let mut envelope = Envelope::with_capacity(width);
    let mut row_in = vec![0; width];
    for row in squared.chunks_exact_mut(width) {
        row_in.copy_from_slice(row);
        envelope.transform(&row_in, FAR, row);
    }
    squared
}

/// Work space of the 1-D transform along a row.
struct Envelope {
    /// Positions of the parabolas in the lower envelope.
    vertex: Vec<usize>,
    /// Left boundary of each parabola's part of the envelope, as the fraction
    /// `(numerator, denominator)` with a positive denominator (`(-1, 0)`: minus
    /// infinity). Kept exact in integers: comparing two boundaries is then two
    /// multiplications, not a division in the loop's critical path.
    from: Vec<(i64, i64)>,
}

impl Envelope {
    fn with_capacity(width: usize) -> Self {
        Self {
            vertex: Vec::with_capacity(width),
            from: Vec::with_capacity(width),
        }
    }

    /// `out[q] = min_p (q - p)^2 + g[p]^2` over the `g[p] < far`
    /// ([`NO_OBSTACLE`] everywhere when there is none).
    fn transform(&mut self, g: &[u32], far: u32, out: &mut [u32]) {
        self.vertex.clear();
        self.from.clear();
        // f(p) + p^2 of the parabola at p (under 2^31).
        let lift = |p: usize| i64::from(g[p]).pow(2) + (p * p) as i64;
        for q in (0..g.len()).filter(|&q| g[q] < far) {
            loop {
                let Some(&p) = self.vertex.last() else {
                    self.vertex.push(q);
                    self.from.push((-1, 0));
                    break;
                };
                // Where the parabolas at p and q meet: num / den.
                let (num, den) = (lift(q) - lift(p), 2 * (q - p) as i64);
                let (z_num, z_den) = self.from[self.from.len() - 1];
                // num / den <= z_num / z_den, both denominators positive.
                if z_den > 0 && num * z_den <= z_num * den {
                    self.vertex.pop();
                    self.from.pop();
                } else {
                    self.vertex.push(q);
                    self.from.push((num, den));
                    break;
                }
            }
        }
        if self.vertex.is_empty() {
            out.fill(NO_OBSTACLE);
            return;
        }
        let mut k = 0;
        for (q, slot) in out.iter_mut().enumerate() {
            // Past the next boundary: z_num / z_den < q.
            while k + 1 < self.vertex.len() && {
                let (z_num, z_den) = self.from[k + 1];
                z_num < q as i64 * z_den
            } {
                k += 1;
            }
            let p = self.vertex[k];
            let dq = q.abs_diff(p) as u64;
            *slot = (dq * dq + u64::from(g[p]).pow(2)) as u32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::grid_map::MapConfig;

    fn grid(width: usize, height: usize, obstacles: &[(usize, usize)], margin: u32) -> PlanGrid {
        let mut occ = vec![Occupancy::Free; width * height];
        for &(x, y) in obstacles {
            occ[y * width + x] = Occupancy::Obstacle;
        }
        PlanGrid::from_occupancy(width, height, 0.05, Point::new(0.0, 0.0), &occ, margin).unwrap()
    }

    #[test]
    fn the_distance_transform_is_the_exact_euclidean_distance() {
        let obstacles = [(3, 4), (17, 9), (10, 0)];
        let g = grid(20, 12, &obstacles, 0);
        for y in 0..12 {
            for x in 0..20 {
                let brute = obstacles
                    .iter()
                    .map(|&(ox, oy)| {
                        ((x as f64 - ox as f64).powi(2) + (y as f64 - oy as f64).powi(2)).sqrt()
                    })
                    .fold(f64::INFINITY, f64::min);
                let got = g.clearance_at(g.cell_centre(x, y)).unwrap() / 0.05;
                assert!((got - brute).abs() < 1e-4, "({x},{y}) {got} != {brute}");
            }
        }
    }

    #[test]
    fn the_distance_transform_matches_brute_force_on_random_windows() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (width, height, density) in [(1, 9, 0.2), (13, 1, 0.3), (31, 17, 0.05), (24, 40, 0.4)] {
            let occ: Vec<Occupancy> = (0..width * height)
                .map(|_| {
                    if rng.random_bool(density) {
                        Occupancy::Obstacle
                    } else {
                        Occupancy::Free
                    }
                })
                .collect();
            let squared = distance_transform(width, height, &occ);
            for y in 0..height {
                for x in 0..width {
                    let brute = (0..width * height)
                        .filter(|&i| occ[i] == Occupancy::Obstacle)
                        .map(|i| {
                            let (ox, oy) = (i % width, i / width);
                            (x.abs_diff(ox).pow(2) + y.abs_diff(oy).pow(2)) as u32
                        })
                        .min()
                        .unwrap_or(NO_OBSTACLE);
                    assert_eq!(squared[y * width + x], brute, "{width}x{height} ({x},{y})");
                }
            }
        }
        let empty = distance_transform(5, 4, &[Occupancy::Free; 20]);
        assert!(empty.iter().all(|&d| d == NO_OBSTACLE));
        let g = grid(5, 4, &[], u32::MAX);
        assert_eq!(
            g.class(2, 2),
            Some(CellClass::Free),
            "no obstacle, no margin"
        );
    }

    #[test]
    fn the_margin_covers_cells_within_its_radius_of_an_obstacle() {
        let g = grid(20, 20, &[(10, 10)], 4);
        assert_eq!(g.class(10, 10), Some(CellClass::Obstacle));
        assert_eq!(g.class(14, 10), Some(CellClass::Margin));
        assert_eq!(g.class(12, 13), Some(CellClass::Margin)); // 4 + 9 <= 16
        assert_eq!(g.class(13, 14), Some(CellClass::Free)); // 9 + 16 > 16
        assert_eq!(g.class(15, 10), Some(CellClass::Free));
        assert!(g.is_blocked(14, 10) && !g.is_blocked(15, 10));
        assert!(g.is_blocked(20, 0), "outside the window is blocked");
        assert_eq!(
            grid(4, 4, &[], 4).clearance_at(Point::new(0.01, 0.01)),
            None
        );
    }

    #[test]
    fn every_point_within_the_free_radius_is_passable() {
        let g = grid(40, 30, &[(10, 10), (25, 20), (30, 5)], 3);
        let mut promised = 0;
        for i in 0..400 {
            let p = Point::new(0.005 * i as f64 * 1.7 % 2.0, 0.0037 * i as f64 % 1.5);
            let r = g.free_radius_m(p);
            if r > 0.0 {
                promised += 1;
            }
            for k in 0..32 {
                let a = k as f64 * std::f64::consts::TAU / 32.0;
                for f in [0.3, 0.7, 0.999] {
                    let q = Point::new(p.x + a.cos() * r * f, p.y + a.sin() * r * f);
                    assert!(r == 0.0 || g.passable_at(q, true), "{p:?} r {r} {q:?}");
                }
            }
        }
        assert!(promised > 100, "{promised}");
        assert_eq!(g.free_radius_m(Point::new(0.5, 0.5)), 0.0, "on an obstacle");
        assert_eq!(g.free_radius_m(Point::new(-0.1, 0.5)), 0.0, "outside");
    }

    #[test]
    fn a_window_of_the_map_agrees_with_the_maps_own_margin_test() {
        let mut map = GridMap::new(MapConfig::default()).unwrap();
        for (x, y, p) in [(5, 5, 0.9), (20, 7, 0.7), (12, 12, 0.2), (-3, 2, 0.95)] {
            map.update(CellIndex::new(x, y), p).unwrap();
        }
        for x in -10..30 {
            map.update(CellIndex::new(x, 0), 0.1).unwrap();
        }
        let min = CellIndex::new(-10, -5);
        let g = PlanGrid::from_map(&map, min, 45, 25).unwrap();
        for y in 0..25 {
            for x in 0..45 {
                let cell = CellIndex::new(min.x + x as i32, min.y + y as i32);
                assert_eq!(g.is_blocked(x, y), map.is_blocked(cell), "{cell:?}");
                let unknown = map.probability(cell).is_none() && !map.is_blocked(cell);
                assert_eq!(
                    g.class(x, y) == Some(CellClass::Unknown),
                    unknown,
                    "{cell:?}"
                );
            }
        }
        let centre = map.cell_centre(CellIndex::new(5, 5));
        assert_eq!(g.class_at(centre), Some(CellClass::Obstacle));
    }

    #[test]
    fn bad_windows_are_refused() {
        let occ = [Occupancy::Free; 4];
        let origin = Point::new(0.0, 0.0);
        let cases = [
            PlanGrid::from_occupancy(0, 4, 0.05, origin, &occ, 1).unwrap_err(),
            PlanGrid::from_occupancy(2, 3, 0.05, origin, &occ, 1).unwrap_err(),
            PlanGrid::from_occupancy(2, 2, 0.0, origin, &occ, 1).unwrap_err(),
            PlanGrid::from_occupancy(2, 2, 0.05, Point::new(f64::NAN, 0.0), &occ, 1).unwrap_err(),
        ];
        let texts: Vec<String> = cases.iter().map(ToString::to_string).collect();
        assert!(texts[0].contains("0x4"), "{}", texts[0]);
        assert!(texts[1].contains("4 cells, expected 6"), "{}", texts[1]);
        assert!(texts[2].contains("resolution") && texts[3].contains("origin"));
    }
}

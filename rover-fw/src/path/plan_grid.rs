//! The grid the planner searches: a dense window of the map with the safety margin
//! applied (thesis 6.2.1: obstacles enlarged by a number of cells, because the
//! planner treats the rover as a point).
//!
//! Every cell is free, unknown, margin or obstacle; a cell is margin when an
//! obstacle cell's centre lies within `margin_cells` (Euclidean) of its own. The
//! distance to the nearest obstacle is exact Euclidean, from two 1-D passes: down
//! the columns the nearest obstacle cell in the column, then along each row the
//! least `dx^2 + column^2` over offsets `dx` out to [`EAGER_CELLS`] (or the margin,
//! when wider). Those offsets are whole shifted rows, a loop the compiler
//! vectorises, and a row stops early once every cell in it has an answer no farther
//! offset can beat. A cell farther than that from every obstacle gets its exact
//! distance on demand from the column table ([`PlanGrid::clearance_at`]); the
//! planner's free radius uses the eager bound there, which is conservative. So the
//! margin, the slow zone of the speed schedule and a path's closest approach all
//! use one exact distance. Outside the window counts as blocked.

use std::fmt;

use crate::nav::Point;
use crate::perception::grid_map::{CellIndex, GridMap};

/// Largest window side, cells.
pub const MAX_SIDE_CELLS: usize = 8192;

/// Distances up to this many cells (0.8 m at 5 cm) are computed for every cell when
/// the grid is built; beyond, on demand.
pub const EAGER_CELLS: u32 = 16;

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
    /// cells, where at most `eager2`; elsewhere some value above `eager2`. In i16:
    /// the row pass's type (the baseline x86-64 vector unit has its min).
    squared: Vec<i16>,
    /// Per cell, cells to the nearest obstacle cell in its column (`FAR`: none).
    column: Vec<u16>,
    /// Square of the distance computed for every cell, cells.
    eager2: u32,
    /// Subtracted from a cell's distance to give the free radius of any point in
    /// it (see [`PlanGrid::free_radius_m`]): the margin plus sqrt 2, cells.
    reach_offset: f64,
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
        let eager = EAGER_CELLS
            .max(margin_cells)
            .min(width.max(height) as u32)
            .min(MAX_EAGER_CELLS);
        let (squared, column) = distance_transform(width, height, occupancy, eager as usize);
        let eager2 = eager * eager;
        let margin2 = u64::from(margin_cells).pow(2);
        let has_obstacle = occupancy.contains(&Occupancy::Obstacle);
        // -1: no cell is within the margin. A margin past the eager reach (over
        // MAX_EAGER_CELLS) looks the far cells' distances up one by one.
        let m2 = if has_obstacle {
            margin2.min(u64::from(eager2)) as i16
        } else {
            -1
        };
        // Within the eager reach d2 <= m2 is exact (and nothing beyond it passes).
        let mut classes: Vec<CellClass> = occupancy
            .iter()
            .zip(&squared)
            .map(|(o, &d2)| match o {
                Occupancy::Obstacle => CellClass::Obstacle,
                _ if d2 <= m2 => CellClass::Margin,
                Occupancy::Free => CellClass::Free,
                Occupancy::Unknown => CellClass::Unknown,
            })
            .collect();
        if has_obstacle && margin2 > u64::from(eager2) {
            for (i, class) in classes.iter_mut().enumerate() {
                let beyond = u32::from(squared[i].unsigned_abs()) > eager2;
                let row = &column[i - i % width..][..width];
                if beyond && far_squared(row, i % width) <= margin2 {
                    *class = CellClass::Margin;
                }
            }
        }
        Ok(Self {
            width,
            height,
            resolution_m,
            origin,
            margin_cells,
            classes,
            squared,
            column,
            eager2,
            reach_offset: f64::from(margin_cells) + std::f64::consts::SQRT_2,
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
        match self.classes[i] {
            CellClass::Obstacle | CellClass::Margin => return None,
            CellClass::Unknown if !unknown_ok => return None,
            _ if !unknown_ok => return Some(0.0),
            _ => {}
        }
        let edge = fx.min(fy).min(w - fx).min(h - fy);
        if !self.has_obstacle {
            return Some(edge);
        }
        // Beyond the eager distance, that distance is a lower bound.
        let d = f64::from(u32::from(self.squared[i].unsigned_abs()).min(self.eager2)).sqrt();
        Some((d - self.reach_offset).max(0.0).min(edge))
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

    /// As [`PlanGrid::clearance_at`] where the distance is within the eager reach;
    /// beyond it, `Err` with that reach in metres, a lower bound (the exact distance
    /// then costs a scan along the row).
    pub(crate) fn near_clearance_at(&self, p: Point) -> Option<Result<f64, f64>> {
        if !self.has_obstacle {
            return None;
        }
        let (x, y) = self.cell_of(p)?;
        let d2 = u32::from(self.squared[y * self.width + x].unsigned_abs());
        Some(if d2 <= self.eager2 {
            Ok(f64::from(d2).sqrt() * self.resolution_m)
        } else {
            Err(f64::from(self.eager2).sqrt() * self.resolution_m)
        })
    }

    /// Distance from the centre of the cell holding `p` to the nearest obstacle
    /// cell's, metres; `None` outside the window or when the window has no obstacle.
    pub fn clearance_at(&self, p: Point) -> Option<f64> {
        if !self.has_obstacle {
            return None;
        }
        let (x, y) = self.cell_of(p)?;
        let i = y * self.width + x;
        let d2 = match u32::from(self.squared[i].unsigned_abs()) {
            d2 if d2 <= self.eager2 => u64::from(d2),
            _ => far_squared(&self.column[y * self.width..][..self.width], x),
        };
        Some((d2 as f64).sqrt() * self.resolution_m)
    }
}

/// Exact squared distance of cell `x` of a row to the nearest obstacle cell, from
/// the row's column distances: offsets outward until the offset alone is no better.
fn far_squared(row: &[u16], x: usize) -> u64 {
    let lift = |c: u16| u64::from(c).pow(2);
    let mut best = lift(row[x]);
    for dx in 1..row.len() {
        let reach = (dx * dx) as u64;
        if reach >= best {
            break;
        }
        for c in [x.checked_sub(dx), Some(x + dx)].into_iter().flatten() {
            if let Some(&c) = row.get(c) {
                best = best.min(reach + lift(c));
            }
        }
    }
    best
}

/// Column distance where a column has no obstacle: its square plus any offset
/// square stays in a `u32`, and above every eager bound.
const FAR: u16 = 1 << 15;

/// Squared distance in cells from each cell to the nearest obstacle cell, exact
/// where at most `eager^2` (`eager` at most [`MAX_EAGER_CELLS`]; see the module
/// text), and the column table.
fn distance_transform(
    width: usize,
    height: usize,
    occupancy: &[Occupancy],
    eager: usize,
) -> (Vec<i16>, Vec<u16>) {
    let mut column = vec![FAR; width * height];
    let mut above = vec![FAR; width];
    for (row, cells) in column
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
        let (lower, upper) = column.split_at_mut((y + 1) * width);
        for (v, u) in lower[y * width..].iter_mut().zip(&upper[..width]) {
            *v = (*v).min(*u + 1);
        }
    }
    // Column squares capped just above the eager square: every sum then fits an
    // i16 and a result is still exact where at most eager^2, and above it where not.
    let cap = (eager * eager + 1) as i16;
    let mut squared = vec![0i16; width * height];
    let mut lifted = vec![0i16; width];
    for (out, col) in squared
        .chunks_exact_mut(width)
        .zip(column.chunks_exact(width))
    {
        for (l, &c) in lifted.iter_mut().zip(col) {
            // Squared in i16 (a vector multiply): 128^2 is past every cap.
            let c = c.min(MAX_EAGER_CELLS as u16 + 1) as i16;
            *l = (c * c).min(cap);
        }
        out.copy_from_slice(&lifted);
        row_offsets(&lifted, eager, out);
    }
    (squared, column)
}

/// Largest eager distance, cells: the row pass's sums fit an i16
/// (2 x 127^2 + 1 < 2^15, and 128^2 < 2^15).
const MAX_EAGER_CELLS: u32 = 127;

/// `out[x] = min(out[x], dx^2 + lifted[x +- dx])` for `dx` in 1..=`eager`
/// (at most [`MAX_EAGER_CELLS`]), stopping once no cell of the row can improve (every
/// `out` at most the next dx^2).
fn row_offsets(lifted: &[i16], eager: usize, out: &mut [i16]) {
    let width = lifted.len();
    for dx in 1..=eager.min(width.saturating_sub(1)) {
        let reach = (dx * dx) as i16;
        if dx % 4 == 1
            && out
                .iter()
                .copied()
                .max()
                .is_some_and(|worst| worst <= reach)
        {
            return;
        }
        // Cell x from the columns at x - dx and x + dx: both in one pass where both
        // exist, one at either end of the row.
        if 2 * dx < width {
            let both = out[dx..width - dx]
                .iter_mut()
                .zip(&lifted[..width - 2 * dx])
                .zip(&lifted[2 * dx..]);
            for ((o, &l), &r) in both {
                *o = (*o).min(l.min(r) + reach);
            }
        }
        let ends = dx.min(width - dx);
        for (o, &r) in out[..ends].iter_mut().zip(&lifted[dx..]) {
            *o = (*o).min(r + reach);
        }
        let from = (width - dx).max(dx);
        for (o, &l) in out[from..].iter_mut().zip(&lifted[from - dx..]) {
            *o = (*o).min(l + reach);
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
    fn distances_and_margins_match_brute_force_near_and_far() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Narrow, wide, cluttered and sparse windows; the sparse ones have cells far
        // beyond the eager distance, found on demand.
        let windows = [
            (1, 9, 0.2, 2),
            (13, 1, 0.3, 3),
            (31, 17, 0.05, 4),
            (24, 40, 0.4, 30),
            (90, 70, 0.0005, 6),
            // A margin past the short row pass's reach takes the wide one.
            (300, 3, 0.003, 128),
        ];
        for (width, height, density, margin) in windows {
            let mut obstacles: Vec<(usize, usize)> = (0..width * height)
                .filter(|_| rng.random_bool(density))
                .map(|i| (i % width, i / width))
                .collect();
            obstacles.push((width / 3, height / 2));
            let g = grid(width, height, &obstacles, margin);
            for y in 0..height {
                for x in 0..width {
                    let brute = obstacles
                        .iter()
                        .map(|&(ox, oy)| x.abs_diff(ox).pow(2) + y.abs_diff(oy).pow(2))
                        .min()
                        .unwrap();
                    let got = g.clearance_at(g.cell_centre(x, y)).unwrap() / 0.05;
                    let want = (brute as f64).sqrt();
                    assert!(
                        (got - want).abs() < 1e-6,
                        "{width}x{height} ({x},{y}) {got} != {want}"
                    );
                    let margin_cell = brute > 0 && brute <= (margin * margin) as usize;
                    assert_eq!(
                        g.class(x, y) == Some(CellClass::Margin),
                        margin_cell,
                        "({x},{y})"
                    );
                }
            }
        }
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

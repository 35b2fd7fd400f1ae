//! The obstacle probability map (thesis 6.2.1 and 6.2.3, Figure 6.6, eq. 6.8).
//!
//! The thesis's recursive grid: a top level indexed by tile, each tile a dense
//! square of cells allocated the first time anything in it is set, so the map grows
//! with where the rover has looked and no further. Every cell is unknown until
//! observed; an observed cell holds an obstacle probability in 0..1, updated by the
//! low-pass rule of eq. 6.8. A cell is an obstacle at or above the obstacle
//! threshold, and blocked when an obstacle lies within the safety margin (thesis
//! 6.2.1: obstacles are enlarged by a number of cells because the planner treats
//! the rover as a point).

use std::collections::HashMap;
use std::fmt;

use crate::nav::Point;

/// Cells on a tile side.
pub const TILE_SIDE: usize = 64;

/// Largest coordinate of a cell index: far beyond any map, small enough that cell
/// arithmetic never overflows.
pub const MAX_CELL_COORD: i32 = 1 << 28;

/// What a tile stores for a cell never observed.
const UNKNOWN: f32 = -1.0;

/// Index of a map cell: cell (x, y) covers `origin + (x, y) * resolution` to one
/// resolution further on each axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CellIndex {
    /// Column, along the map's x axis.
    pub x: i32,
    /// Row, along the map's y axis.
    pub y: i32,
}

impl CellIndex {
    /// The index (x, y).
    pub const fn new(x: i32, y: i32) -> Self {
        Self { x, y }
    }
}

/// Map settings a lab tunes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapConfig {
    /// Cell side, metres (thesis examples: 0.05).
    pub resolution_m: f64,
    /// Trust in a new measurement, nu of eq. 6.8 (near 1 follows each image).
    pub nu: f32,
    /// Probability at and above which a cell is an obstacle.
    pub obstacle_threshold: f32,
    /// Safety margin around obstacles, cells (thesis Figure 6.17: 4 = 20 cm).
    pub margin_cells: u32,
    /// Most tiles the map may allocate (memory bound: 16 KiB each).
    pub max_tiles: usize,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            // The thesis favours new measurements because dead reckoning drifts.
            nu: 0.6,
            obstacle_threshold: 0.5,
            margin_cells: 4,
            max_tiles: 4096,
        }
    }
}

/// Why the map refused a setting or an update.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum MapError {
    /// A setting is outside its range.
    Config {
        /// The setting.
        key: &'static str,
        /// Its range.
        range: &'static str,
    },
    /// Allocating one more tile would pass `max_tiles`.
    Full {
        /// The limit.
        max_tiles: usize,
    },
    /// A cell index is beyond [`MAX_CELL_COORD`].
    OutOfRange(CellIndex),
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config { key, range } => write!(f, "map setting {key} must be {range}"),
            Self::Full { max_tiles } => write!(
                f,
                "the map is full ({max_tiles} tiles of {TILE_SIDE}x{TILE_SIDE} cells): raise max_tiles or save and clear it"
            ),
            Self::OutOfRange(c) => write!(f, "map cell ({}, {}) is out of range", c.x, c.y),
        }
    }
}

impl core::error::Error for MapError {}

impl MapConfig {
    /// Checks every value against its range (one row per key).
    pub fn validate(&self) -> Result<(), MapError> {
        let rows: [(&'static str, bool, &'static str); 5] = [
            (
                "resolution_m",
                self.resolution_m.is_finite() && (0.001..=10.0).contains(&self.resolution_m),
                "0.001..=10 metres",
            ),
            ("nu", self.nu > 0.0 && self.nu <= 1.0, "in (0, 1]"),
            (
                "obstacle_threshold",
                self.obstacle_threshold > 0.0 && self.obstacle_threshold <= 1.0,
                "in (0, 1]",
            ),
            ("margin_cells", self.margin_cells <= 64, "0..=64"),
            (
                "max_tiles",
                (1..=1_000_000).contains(&self.max_tiles),
                "1..=1000000",
            ),
        ];
        match rows.into_iter().find(|(_, ok, _)| !ok) {
            Some((key, _, range)) => Err(MapError::Config { key, range }),
            None => Ok(()),
        }
    }
}

/// One allocated square of cells.
struct Tile {
    cells: Box<[f32; TILE_SIDE * TILE_SIDE]>,
}

impl Tile {
    fn new() -> Self {
        Self {
            cells: Box::new([UNKNOWN; TILE_SIDE * TILE_SIDE]),
        }
    }
}

/// Splits a cell coordinate into (tile, offset inside the tile).
fn split(v: i32) -> (i32, usize) {
    let side = TILE_SIDE as i32;
    (v.div_euclid(side), v.rem_euclid(side) as usize)
}

/// The obstacle probability map.
pub struct GridMap {
    config: MapConfig,
    origin: Point,
    tiles: HashMap<(i32, i32), Tile>,
}

impl fmt::Debug for GridMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GridMap")
            .field("config", &self.config)
            .field("origin", &self.origin)
            .field("tiles", &self.tiles.len())
            .finish()
    }
}

impl GridMap {
    /// An empty map (every cell unknown) with cell (0, 0) at the map frame's origin.
    pub fn new(config: MapConfig) -> Result<Self, MapError> {
        Self::with_origin(config, Point::new(0.0, 0.0))
    }

    /// An empty map whose cell (0, 0) has its lower-left corner at `origin`.
    pub fn with_origin(config: MapConfig, origin: Point) -> Result<Self, MapError> {
        config.validate()?;
        if !(origin.x.is_finite() && origin.y.is_finite()) {
            return Err(MapError::Config {
                key: "origin",
                range: "finite",
            });
        }
        Ok(Self {
            config,
            origin,
            tiles: HashMap::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &MapConfig {
        &self.config
    }

    /// Cell side, metres.
    pub fn resolution_m(&self) -> f64 {
        self.config.resolution_m
    }

    /// Lower-left corner of cell (0, 0) in the map frame.
    pub fn origin(&self) -> Point {
        self.origin
    }

    /// Tiles allocated so far.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// The cell holding `point`, or `None` for a non-finite point or one beyond
    /// [`MAX_CELL_COORD`] cells.
    pub fn cell_of(&self, point: Point) -> Option<CellIndex> {
        let r = self.config.resolution_m;
        let fx = ((point.x - self.origin.x) / r).floor();
        let fy = ((point.y - self.origin.y) / r).floor();
        let limit = f64::from(MAX_CELL_COORD);
        // NaN fails both comparisons.
        if fx.abs() < limit && fy.abs() < limit {
            Some(CellIndex::new(fx as i32, fy as i32))
        } else {
            None
        }
    }

    /// Centre of `cell` in the map frame.
    pub fn cell_centre(&self, cell: CellIndex) -> Point {
        let r = self.config.resolution_m;
        Point::new(
            self.origin.x + (f64::from(cell.x) + 0.5) * r,
            self.origin.y + (f64::from(cell.y) + 0.5) * r,
        )
    }

    /// Obstacle probability of `cell`, `None` while it is unknown.
    pub fn probability(&self, cell: CellIndex) -> Option<f32> {
        let ((tx, ox), (ty, oy)) = (split(cell.x), split(cell.y));
        let p = self.tiles.get(&(tx, ty))?.cells[oy * TILE_SIDE + ox];
        (p >= 0.0).then_some(p)
    }

    /// The stored value of `cell`, allocating its tile if needed.
    fn slot(&mut self, cell: CellIndex) -> Result<&mut f32, MapError> {
        if cell.x.abs() >= MAX_CELL_COORD || cell.y.abs() >= MAX_CELL_COORD {
            return Err(MapError::OutOfRange(cell));
        }
        let ((tx, ox), (ty, oy)) = (split(cell.x), split(cell.y));
        let full = self.tiles.len() >= self.config.max_tiles;
        let tile = match self.tiles.entry((tx, ty)) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(_) if full => {
                return Err(MapError::Full {
                    max_tiles: self.config.max_tiles,
                });
            }
            std::collections::hash_map::Entry::Vacant(e) => e.insert(Tile::new()),
        };
        Ok(&mut tile.cells[oy * TILE_SIDE + ox])
    }

    /// Folds one measurement into `cell` by eq. 6.8, `P <- (1 - nu) P + nu M`; the
    /// first measurement of an unknown cell is taken as it is. The measurement is
    /// clamped to 0..1; a NaN one is ignored.
    pub fn update(&mut self, cell: CellIndex, measurement: f32) -> Result<(), MapError> {
        if measurement.is_nan() {
            return Ok(());
        }
        let m = measurement.clamp(0.0, 1.0);
        let nu = self.config.nu;
        let slot = self.slot(cell)?;
        *slot = if *slot < 0.0 {
            m
        } else {
            (1.0 - nu) * *slot + nu * m
        };
        Ok(())
    }

    /// Sets `cell` to `probability` (clamped to 0..1), or back to unknown with
    /// `None`; used when loading a saved map.
    pub fn set(&mut self, cell: CellIndex, probability: Option<f32>) -> Result<(), MapError> {
        let value = match probability {
            Some(p) if !p.is_nan() => p.clamp(0.0, 1.0),
            _ => UNKNOWN,
        };
        if value < 0.0 && self.probability(cell).is_none() {
            // Unknown stays unknown without allocating a tile.
            return Ok(());
        }
        *self.slot(cell)? = value;
        Ok(())
    }

    /// Whether `cell` is an obstacle (known, at or above the obstacle threshold).
    pub fn is_obstacle(&self, cell: CellIndex) -> bool {
        self.probability(cell)
            .is_some_and(|p| p >= self.config.obstacle_threshold)
    }

    /// Whether `cell` is an obstacle or within `margin_cells` (Euclidean, in cells)
    /// of one: thesis 6.2.1's isObstacle, true "even if the probability is less than
    /// 0.5, because of the margin of safety".
    pub fn is_blocked(&self, cell: CellIndex) -> bool {
        let m = self.config.margin_cells as i32;
        let limit = m * m;
        (-m..=m).any(|dy| {
            (-m..=m).any(|dx| {
                dx * dx + dy * dy <= limit
                    && self.is_obstacle(CellIndex::new(cell.x + dx, cell.y + dy))
            })
        })
    }

    /// The smallest box of cells holding every known cell: `(lowest corner, size
    /// (width, height))`, or `None` when nothing is known.
    pub fn known_bounds(&self) -> Option<(CellIndex, (usize, usize))> {
        let mut lo = (i32::MAX, i32::MAX);
        let mut hi = (i32::MIN, i32::MIN);
        let side = TILE_SIDE as i32;
        for (&(tx, ty), tile) in &self.tiles {
            for (i, &p) in tile.cells.iter().enumerate() {
                if p >= 0.0 {
                    let x = tx * side + (i % TILE_SIDE) as i32;
                    let y = ty * side + (i / TILE_SIDE) as i32;
                    lo = (lo.0.min(x), lo.1.min(y));
                    hi = (hi.0.max(x), hi.1.max(y));
                }
            }
        }
        (lo.0 <= hi.0).then(|| {
            let size = ((hi.0 - lo.0 + 1) as usize, (hi.1 - lo.1 + 1) as usize);
            (CellIndex::new(lo.0, lo.1), size)
        })
    }

    /// The probabilities of a `width` x `height` box of cells from `min`, row-major
    /// with row 0 at `min.y` (`None` = unknown); read tile by tile.
    pub fn window(&self, min: CellIndex, width: usize, height: usize) -> Vec<Option<f32>> {
        let mut out = vec![None; width * height];
        let side = TILE_SIDE as i64;
        let (x0, y0) = (i64::from(min.x), i64::from(min.y));
        let (x1, y1) = (x0 + width as i64, y0 + height as i64);
        for ty in y0.div_euclid(side)..=(y1 - 1).div_euclid(side) {
            for tx in x0.div_euclid(side)..=(x1 - 1).div_euclid(side) {
                let Some(tile) = self.tiles.get(&(tx as i32, ty as i32)) else {
                    continue;
                };
                let (cx0, cy0) = ((tx * side).max(x0), (ty * side).max(y0));
                let (cx1, cy1) = (((tx + 1) * side).min(x1), ((ty + 1) * side).min(y1));
                for y in cy0..cy1 {
                    let row = ((y - ty * side) as usize) * TILE_SIDE;
                    let out_row = ((y - y0) as usize) * width;
                    for x in cx0..cx1 {
                        let p = tile.cells[row + (x - tx * side) as usize];
                        out[out_row + (x - x0) as usize] = (p >= 0.0).then_some(p);
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> GridMap {
        GridMap::new(MapConfig::default()).unwrap()
    }

    #[test]
    fn cells_are_unknown_until_observed_and_unknown_is_not_free() {
        let mut m = map();
        let c = CellIndex::new(3, -7);
        assert_eq!(m.probability(c), None);
        assert!(!m.is_obstacle(c));
        m.update(c, 0.0).unwrap();
        assert_eq!(m.probability(c), Some(0.0));
        assert_eq!(m.probability(CellIndex::new(4, -7)), None);
    }

    #[test]
    fn repeated_measurements_follow_the_low_pass_rule() {
        // Eq. 6.8 with nu = 0.6: 1.0, then 0.0 -> 0.4, then 0.0 -> 0.16.
        let mut m = map();
        let c = CellIndex::new(0, 0);
        m.update(c, 1.0).unwrap();
        m.update(c, 0.0).unwrap();
        assert!((m.probability(c).unwrap() - 0.4).abs() < 1e-6);
        m.update(c, 0.0).unwrap();
        assert!((m.probability(c).unwrap() - 0.16).abs() < 1e-6);
        m.update(c, f32::NAN).unwrap();
        m.update(c, 7.0).unwrap(); // clamped to 1
        assert!((m.probability(c).unwrap() - 0.664).abs() < 1e-6);
    }

    #[test]
    fn tiles_are_allocated_only_where_cells_are_set_and_the_limit_holds() {
        let config = MapConfig {
            max_tiles: 2,
            ..MapConfig::default()
        };
        let mut m = GridMap::new(config).unwrap();
        assert_eq!(m.tile_count(), 0);
        m.update(CellIndex::new(0, 0), 0.2).unwrap();
        m.update(CellIndex::new(63, 63), 0.2).unwrap();
        assert_eq!(m.tile_count(), 1);
        m.update(CellIndex::new(-1, 0), 0.2).unwrap();
        assert_eq!(m.tile_count(), 2);
        m.set(CellIndex::new(500, 500), None).unwrap();
        assert_eq!(m.tile_count(), 2, "setting unknown allocates nothing");
        let err = m.update(CellIndex::new(1000, 0), 0.5).unwrap_err();
        assert!(err.to_string().contains("map is full (2 tiles"), "{err}");
        let err = m
            .update(CellIndex::new(MAX_CELL_COORD, 0), 0.5)
            .unwrap_err();
        assert!(matches!(err, MapError::OutOfRange(_)));
    }

    #[test]
    fn points_map_to_cells_from_the_origin_and_back_to_the_centre() {
        let m = GridMap::with_origin(MapConfig::default(), Point::new(-1.0, 2.0)).unwrap();
        assert_eq!(m.cell_of(Point::new(-1.0, 2.0)), Some(CellIndex::new(0, 0)));
        assert_eq!(
            m.cell_of(Point::new(-1.01, 2.26)),
            Some(CellIndex::new(-1, 5))
        );
        let centre = m.cell_centre(CellIndex::new(-1, 5));
        assert!((centre.x + 1.025).abs() < 1e-12 && (centre.y - 2.275).abs() < 1e-12);
        assert_eq!(m.cell_of(Point::new(f64::NAN, 0.0)), None);
        assert_eq!(m.cell_of(Point::new(1e12, 0.0)), None);
    }

    #[test]
    fn the_margin_blocks_cells_within_its_radius_of_an_obstacle_only() {
        let mut m = map(); // margin 4 cells
        m.update(CellIndex::new(10, 10), 0.9).unwrap();
        m.update(CellIndex::new(30, 10), 0.3).unwrap(); // known, below threshold
        assert!(m.is_obstacle(CellIndex::new(10, 10)));
        assert!(m.is_blocked(CellIndex::new(14, 10)));
        assert!(m.is_blocked(CellIndex::new(12, 13))); // 2^2 + 3^2 = 13 <= 16
        assert!(!m.is_blocked(CellIndex::new(13, 14))); // 9 + 16 = 25 > 16
        assert!(!m.is_blocked(CellIndex::new(15, 10)));
        assert!(!m.is_blocked(CellIndex::new(30, 10)));
    }

    #[test]
    fn a_window_reads_known_cells_across_tiles_and_unknown_elsewhere() {
        let mut m = map();
        m.update(CellIndex::new(-1, -1), 0.25).unwrap();
        m.update(CellIndex::new(64, 0), 0.75).unwrap();
        let w = m.window(CellIndex::new(-2, -1), 70, 2);
        assert_eq!(w[1], Some(0.25));
        assert_eq!(w[70 + 66], Some(0.75));
        assert_eq!(w.iter().filter(|p| p.is_some()).count(), 2);
        assert_eq!(m.known_bounds(), Some((CellIndex::new(-1, -1), (66, 2))));
        assert_eq!(map().known_bounds(), None);
    }

    #[test]
    fn bad_settings_are_refused_with_the_key_named() {
        let d = MapConfig::default();
        for (config, key) in [
            (
                MapConfig {
                    resolution_m: 0.0,
                    ..d
                },
                "resolution_m",
            ),
            (
                MapConfig {
                    resolution_m: f64::NAN,
                    ..d
                },
                "resolution_m",
            ),
            (MapConfig { nu: 0.0, ..d }, "nu"),
            (
                MapConfig {
                    obstacle_threshold: 1.5,
                    ..d
                },
                "obstacle_threshold",
            ),
            (
                MapConfig {
                    margin_cells: 65,
                    ..d
                },
                "margin_cells",
            ),
            (MapConfig { max_tiles: 0, ..d }, "max_tiles"),
        ] {
            let err = GridMap::new(config).unwrap_err().to_string();
            assert!(err.contains(key), "{key}: {err}");
        }
    }
}

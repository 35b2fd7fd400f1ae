//! The map on disk in the ROS `map_server` format, so ROS tools open the rover's
//! maps and maps made elsewhere load.
//!
//! A map is a small YAML file naming a binary PGM (P5) image, with `resolution`
//! (metres per pixel), `origin` (`[x, y, yaw]` of the image's lower-left pixel),
//! `negate`, `occupied_thresh`, `free_thresh` and optionally `mode`. The image's top
//! row is the map's highest y. Reading follows `map_server`: a pixel's occupancy is
//! `(255 - value) / 255` (after `negate`); above `occupied_thresh` it is occupied,
//! below `free_thresh` free, and in between unknown (`trinary`, the default) or a
//! scaled probability (`scale`); `raw` takes the value as a percentage. Writing
//! uses `trinary`: occupied 0, free 254, unknown 205.
//!
//! A map file is outside input: sizes are bounded before anything is allocated,
//! every value is range-checked, and a bad file gives an error naming the file and
//! what is wrong, never a panic.

use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::nav::Point;

use super::grid_map::{CellIndex, GridMap, MapConfig, MapError, TILE_SIDE};

/// Pixel value written for an occupied cell.
pub const OCCUPIED_PIXEL: u8 = 0;
/// Pixel value written for a free cell.
pub const FREE_PIXEL: u8 = 254;
/// Pixel value written for an unknown cell (`map_server` trinary convention).
pub const UNKNOWN_PIXEL: u8 = 205;

/// `occupied_thresh` written with every map (the ROS default).
const SAVE_OCCUPIED_THRESH: f64 = 0.65;
/// `free_thresh` written with every map (the ROS default).
const SAVE_FREE_THRESH: f64 = 0.196;

/// Bounds on what a map file may ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MapFileLimits {
    /// Largest YAML file, bytes.
    pub max_yaml_bytes: u64,
    /// Largest image side, pixels.
    pub max_side_px: usize,
    /// Largest image, pixels (width x height).
    pub max_pixels: usize,
}

impl Default for MapFileLimits {
    fn default() -> Self {
        Self {
            max_yaml_bytes: 64 * 1024,
            max_side_px: 16_384,
            // 200 m x 200 m at 5 cm: 16 M cells, 64 MB of tiles at most.
            max_pixels: 16 * 1024 * 1024,
        }
    }
}

/// How pixel values become occupancy (`map_server`'s `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapMode {
    /// Occupied, free or unknown.
    Trinary,
    /// Between the thresholds, a probability scaled between them.
    Scale,
    /// The pixel value is the occupancy in percent; above 100 is unknown.
    Raw,
}

/// The YAML half of a map file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapMetadata {
    /// The image file as written in the YAML (relative to the YAML's folder).
    pub image: String,
    /// Metres per pixel.
    pub resolution_m: f64,
    /// `[x, y, yaw]` of the image's lower-left pixel in the map frame.
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below which a pixel is free.
    pub free_thresh: f64,
    /// How in-between pixels are read.
    pub mode: MapMode,
}

/// What went wrong with a map file.
#[derive(Debug)]
#[non_exhaustive]
pub enum MapFileError {
    /// A file could not be read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The YAML is not a map description.
    Yaml {
        /// 1-based line, 0 when the problem is the file as a whole.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The image is not a usable PGM.
    Pgm(String),
    /// A file is larger than its limit.
    TooLarge {
        /// Which file.
        what: &'static str,
        /// Its size, bytes or pixels.
        size: u64,
        /// The limit.
        limit: u64,
    },
    /// The map could not hold the loaded cells.
    Map(MapError),
}

impl fmt::Display for MapFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "map file {}: {source}", path.display()),
            Self::Yaml { line: 0, message } => write!(f, "map YAML: {message}"),
            Self::Yaml { line, message } => write!(f, "map YAML line {line}: {message}"),
            Self::Pgm(message) => write!(f, "map image: {message}"),
            Self::TooLarge { what, size, limit } => {
                write!(f, "map {what} is too large: {size}, the limit is {limit}")
            }
            Self::Map(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for MapFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Map(e) => Some(e),
            _ => None,
        }
    }
}

fn yaml_err(line: usize, message: impl Into<String>) -> MapFileError {
    MapFileError::Yaml {
        line,
        message: message.into(),
    }
}

/// Cuts a `#` comment off a line, outside quotes.
fn strip_comment(line: &str) -> &str {
    let mut quote = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') => return &line[..i],
            _ => {}
        }
    }
    line
}

/// A scalar with its quotes removed.
fn unquote(value: &str) -> &str {
    let v = value.trim();
    for q in ['"', '\''] {
        if v.len() >= 2 && v.starts_with(q) && v.ends_with(q) {
            return &v[1..v.len() - 1];
        }
    }
    v
}

fn number(line: usize, key: &str, value: &str) -> Result<f64, MapFileError> {
    let v: f64 = unquote(value)
        .parse()
        .map_err(|_| yaml_err(line, format!("{key} is {value:?}, not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(yaml_err(line, format!("{key} must be finite")))
    }
}

/// Parses the YAML of a map: a flat mapping of the `map_server` keys. Keys other
/// tools add are ignored; a key given twice, a missing key or a value out of range
/// is an error.
pub fn parse_yaml(text: &str) -> Result<MapMetadata, MapFileError> {
    let mut fields: Vec<(&str, &str, usize)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = strip_comment(raw);
        if content.trim().is_empty() || content.trim() == "---" {
            continue;
        }
        if content.starts_with([' ', '\t']) {
            return Err(yaml_err(
                line,
                "nested values are not part of a map description",
            ));
        }
        let (key, value) = content
            .split_once(':')
            .ok_or_else(|| yaml_err(line, "expected `key: value`"))?;
        let key = unquote(key);
        if fields.iter().any(|(k, _, _)| *k == key) {
            return Err(yaml_err(line, format!("{key} is given twice")));
        }
        fields.push((key, value.trim(), line));
    }
    let get = |key: &str| {
        fields
            .iter()
            .find(|(k, _, _)| *k == key)
            .map(|(_, v, l)| (*v, *l))
    };
    let need = |key: &str| get(key).ok_or_else(|| yaml_err(0, format!("missing key {key}")));

    let (image, line) = need("image")?;
    let image = unquote(image).to_owned();
    if image.is_empty() || image.len() > 4096 {
        return Err(yaml_err(
            line,
            "image must name a file (1..=4096 characters)",
        ));
    }
    let (value, line) = need("resolution")?;
    let resolution_m = number(line, "resolution", value)?;
    if !(0.001..=10.0).contains(&resolution_m) {
        return Err(yaml_err(
            line,
            "resolution must be 0.001..=10 metres per pixel",
        ));
    }
    let (value, line) = need("origin")?;
    let origin = parse_origin(line, value)?;
    let (value, line) = need("negate")?;
    let negate = match unquote(value) {
        "0" | "false" | "False" => false,
        "1" | "true" | "True" => true,
        other => {
            return Err(yaml_err(
                line,
                format!("negate is {other:?}, expected 0 or 1"),
            ));
        }
    };
    let threshold = |key: &str| -> Result<(f64, usize), MapFileError> {
        let (value, line) = need(key)?;
        let v = number(line, key, value)?;
        if (0.0..=1.0).contains(&v) {
            Ok((v, line))
        } else {
            Err(yaml_err(line, format!("{key} must be 0..=1")))
        }
    };
    let (occupied_thresh, _) = threshold("occupied_thresh")?;
    let (free_thresh, line) = threshold("free_thresh")?;
    if free_thresh >= occupied_thresh {
        return Err(yaml_err(line, "free_thresh must be below occupied_thresh"));
    }
    let mode = match get("mode").map(|(v, l)| (unquote(v), l)) {
        None | Some(("trinary", _)) => MapMode::Trinary,
        Some(("scale", _)) => MapMode::Scale,
        Some(("raw", _)) => MapMode::Raw,
        Some((other, line)) => {
            return Err(yaml_err(
                line,
                format!("mode is {other:?}, expected trinary, scale or raw"),
            ));
        }
    };
    Ok(MapMetadata {
        image,
        resolution_m,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// `[x, y, yaw]`, each finite and within a million metres; only yaw 0 is supported.
fn parse_origin(line: usize, value: &str) -> Result<[f64; 3], MapFileError> {
    let inner = value
        .trim()
        .strip_prefix('[')
        .and_then(|v| v.strip_suffix(']'))
        .ok_or_else(|| yaml_err(line, "origin must be [x, y, yaw]"))?;
    let parts: Vec<&str> = inner.split(',').collect();
    if parts.len() != 3 {
        return Err(yaml_err(
            line,
            format!("origin has {} values, expected 3 (x, y, yaw)", parts.len()),
        ));
    }
    let mut origin = [0.0; 3];
    for (slot, part) in origin.iter_mut().zip(parts) {
        *slot = number(line, "origin", part)?;
        if slot.abs() > 1e6 {
            return Err(yaml_err(line, "origin values must be within 1e6 metres"));
        }
    }
    if origin[2].abs() > 1e-9 {
        return Err(yaml_err(
            line,
            "a rotated origin (yaw not 0) is not supported",
        ));
    }
    Ok(origin)
}

/// A decoded 8-bit greyscale image, row 0 on top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pgm {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Row-major values scaled to 0..=255.
    pub pixels: Vec<u8>,
}

/// Reads one header token (skipping whitespace and `#` comments), naming the
/// field when it is missing or longer than nine digits.
fn header_number(bytes: &[u8], pos: &mut usize, what: &str) -> Result<usize, MapFileError> {
    super::netpbm::header_number(bytes, pos)
        .ok_or_else(|| MapFileError::Pgm(format!("the header's {what} is missing or not a number")))
}

/// Decodes a binary PGM (P5) with a maximum value up to 255, checking the size
/// against `limits` before touching the data.
pub fn parse_pgm(bytes: &[u8], limits: &MapFileLimits) -> Result<Pgm, MapFileError> {
    match bytes.get(..2) {
        Some(b"P5") => {}
        Some(b"P2") => {
            return Err(MapFileError::Pgm(
                "ASCII PGM (P2) is not supported, save it as binary P5".into(),
            ));
        }
        _ => return Err(MapFileError::Pgm("not a binary PGM (P5) image".into())),
    }
    let mut pos = 2;
    let width = header_number(bytes, &mut pos, "width")?;
    let height = header_number(bytes, &mut pos, "height")?;
    let maxval = header_number(bytes, &mut pos, "maximum value")?;
    let side = limits.max_side_px;
    if width == 0 || height == 0 || width > side || height > side {
        return Err(MapFileError::Pgm(format!(
            "size {width}x{height} is outside 1..={side} pixels a side"
        )));
    }
    let pixels = width * height;
    if pixels > limits.max_pixels {
        return Err(MapFileError::TooLarge {
            what: "image",
            size: pixels as u64,
            limit: limits.max_pixels as u64,
        });
    }
    if !(1..=255).contains(&maxval) {
        return Err(MapFileError::Pgm(format!(
            "maximum value {maxval} is outside 1..=255 (16-bit PGM is not supported)"
        )));
    }
    // Exactly one whitespace byte separates the header from the data.
    if !bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
        return Err(MapFileError::Pgm(
            "the header does not end in whitespace".into(),
        ));
    }
    let data = &bytes[pos + 1..];
    if data.len() != pixels {
        return Err(MapFileError::Pgm(format!(
            "{} data bytes for {width}x{height} pixels (expected {pixels})",
            data.len()
        )));
    }
    let scale = |v: u8| (usize::from(v.min(maxval as u8)) * 255 / maxval) as u8;
    Ok(Pgm {
        width,
        height,
        pixels: data.iter().map(|&v| scale(v)).collect(),
    })
}

/// Encodes an 8-bit binary PGM.
pub fn encode_pgm(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    let mut out = format!("P5\n# rover-fw occupancy map\n{width} {height}\n255\n").into_bytes();
    out.extend_from_slice(pixels);
    out
}

/// The occupancy probability of one pixel under `meta` (`None` = unknown), as
/// `map_server` reads it.
pub fn pixel_probability(value: u8, meta: &MapMetadata) -> Option<f32> {
    let v = if meta.negate { 255 - value } else { value };
    if meta.mode == MapMode::Raw {
        return (v <= 100).then(|| f32::from(v) / 100.0);
    }
    let occupancy = f64::from(255 - v) / 255.0;
    if occupancy > meta.occupied_thresh {
        Some(1.0)
    } else if occupancy < meta.free_thresh {
        Some(0.0)
    } else if meta.mode == MapMode::Trinary {
        None
    } else {
        let ratio = (occupancy - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh);
        Some(ratio as f32)
    }
}

/// Reads at most `limit` bytes of `path`; more is an error.
fn read_bounded(path: &Path, limit: u64, what: &'static str) -> Result<Vec<u8>, MapFileError> {
    let io = |source| MapFileError::Io {
        path: path.to_owned(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(MapFileError::TooLarge {
            what,
            size: bytes.len() as u64,
            limit,
        });
    }
    Ok(bytes)
}

/// Loads a `map_server` map: the YAML at `yaml_path` and the image it names. The
/// map takes its resolution and origin from the file and the other settings from
/// `config` (its tile limit is raised to fit the image, which `limits` bounds).
pub fn load_map(
    yaml_path: &Path,
    config: MapConfig,
    limits: &MapFileLimits,
) -> Result<GridMap, MapFileError> {
    let yaml = read_bounded(yaml_path, limits.max_yaml_bytes, "YAML file")?;
    let text = std::str::from_utf8(&yaml).map_err(|_| yaml_err(0, "the file is not UTF-8 text"))?;
    let meta = parse_yaml(text)?;
    let image_path = yaml_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&meta.image);
    // Header (at most a few hundred bytes of comments) plus the largest image.
    let image_limit = limits.max_pixels as u64 + 4096;
    let bytes = read_bounded(&image_path, image_limit, "image file")?;
    let pgm = parse_pgm(&bytes, limits)?;
    map_from_image(&pgm, &meta, config)
}

/// Builds the map a decoded image and its metadata describe.
pub fn map_from_image(
    pgm: &Pgm,
    meta: &MapMetadata,
    config: MapConfig,
) -> Result<GridMap, MapFileError> {
    let tiles = pgm.width.div_ceil(TILE_SIDE) * pgm.height.div_ceil(TILE_SIDE) + 4;
    let config = MapConfig {
        resolution_m: meta.resolution_m,
        max_tiles: config.max_tiles.max(tiles),
        ..config
    };
    let origin = Point::new(meta.origin[0], meta.origin[1]);
    let mut map = GridMap::with_origin(config, origin).map_err(MapFileError::Map)?;
    for (row, line) in pgm.pixels.chunks_exact(pgm.width).enumerate() {
        // The image's top row is the map's highest y.
        let y = (pgm.height - 1 - row) as i32;
        for (x, &value) in line.iter().enumerate() {
            if let Some(p) = pixel_probability(value, meta) {
                map.set(CellIndex::new(x as i32, y), Some(p))
                    .map_err(MapFileError::Map)?;
            }
        }
    }
    Ok(map)
}

/// Saves `map` as `yaml_path` plus a PGM of the same name beside it, covering every
/// known cell (a map with none gives one unknown pixel at the origin). Cells at or
/// above the map's obstacle threshold are written occupied, other known cells free.
pub fn save_map(map: &GridMap, yaml_path: &Path) -> Result<(), MapFileError> {
    let (lo, (width, height)) = map.known_bounds().unwrap_or((CellIndex::new(0, 0), (1, 1)));
    let cells = map.window(lo, width, height);
    let threshold = map.config().obstacle_threshold;
    let mut pixels = Vec::with_capacity(width * height);
    for row in (0..height).rev() {
        pixels.extend(
            cells[row * width..(row + 1) * width]
                .iter()
                .map(|p| match p {
                    None => UNKNOWN_PIXEL,
                    Some(p) if *p >= threshold => OCCUPIED_PIXEL,
                    Some(_) => FREE_PIXEL,
                }),
        );
    }
    let image_path = yaml_path.with_extension("pgm");
    let image_name = image_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map.pgm".to_owned());
    let r = map.resolution_m();
    let origin = Point::new(
        map.origin().x + f64::from(lo.x) * r,
        map.origin().y + f64::from(lo.y) * r,
    );
    let yaml = format!(
        "image: {image_name}\nresolution: {r:.6}\norigin: [{:.6}, {:.6}, 0.000000]\nnegate: 0\noccupied_thresh: {SAVE_OCCUPIED_THRESH}\nfree_thresh: {SAVE_FREE_THRESH}\nmode: trinary\n",
        origin.x, origin.y
    );
    let write = |path: &Path, bytes: &[u8]| {
        std::fs::write(path, bytes).map_err(|source| MapFileError::Io {
            path: path.to_owned(),
            source,
        })
    };
    write(&image_path, &encode_pgm(width, height, &pixels))?;
    write(yaml_path, yaml.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const MAP_SAVER_YAML: &str = "image: lab.pgm\nresolution: 0.050000\norigin: [-1.000000, 2.000000, 0.000000]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n\n";

    /// A map_saver-style image: 3 x 2, top row occupied/free/unknown, bottom row
    /// free/unknown/occupied.
    fn map_saver_pgm() -> Vec<u8> {
        let mut bytes = b"P5\n# CREATOR: map_saver.cpp 0.050 m/pix\n3 2\n255\n".to_vec();
        bytes.extend_from_slice(&[0, 254, 205, 254, 205, 0]);
        bytes
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("map-file-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_map_saved_by_ros_map_saver_loads_with_rows_flipped_and_unknown_kept() {
        let dir = temp_dir("ros");
        std::fs::write(dir.join("lab.yaml"), MAP_SAVER_YAML).unwrap();
        std::fs::write(dir.join("lab.pgm"), map_saver_pgm()).unwrap();
        let map = load_map(
            &dir.join("lab.yaml"),
            MapConfig::default(),
            &MapFileLimits::default(),
        )
        .unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(map.origin(), Point::new(-1.0, 2.0));
        assert_eq!(map.resolution_m(), 0.05);
        // Top image row is y = 1.
        assert_eq!(map.probability(CellIndex::new(0, 1)), Some(1.0));
        assert_eq!(map.probability(CellIndex::new(1, 1)), Some(0.0));
        assert_eq!(map.probability(CellIndex::new(2, 1)), None);
        assert_eq!(map.probability(CellIndex::new(0, 0)), Some(0.0));
        assert_eq!(map.probability(CellIndex::new(1, 0)), None);
        assert_eq!(map.probability(CellIndex::new(2, 0)), Some(1.0));
        // The lower-left pixel's cell starts at the origin.
        assert_eq!(
            map.cell_of(Point::new(-0.99, 2.01)),
            Some(CellIndex::new(0, 0))
        );
    }

    #[test]
    fn a_saved_map_loads_back_with_the_same_obstacles_free_cells_and_unknowns() {
        let mut map = GridMap::with_origin(MapConfig::default(), Point::new(0.5, -0.25)).unwrap();
        map.update(CellIndex::new(-3, 4), 0.9).unwrap();
        map.update(CellIndex::new(70, -2), 0.1).unwrap();
        map.update(CellIndex::new(10, 10), 0.5).unwrap();
        let dir = temp_dir("round");
        let yaml = dir.join("rover.yaml");
        save_map(&map, &yaml).unwrap();
        let text = std::fs::read_to_string(&yaml).unwrap();
        assert!(
            text.contains("image: rover.pgm") && text.contains("mode: trinary"),
            "{text}"
        );
        let back = load_map(&yaml, MapConfig::default(), &MapFileLimits::default()).unwrap();
        let pgm = std::fs::read(dir.join("rover.pgm")).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            pgm.iter()
                .rev()
                .take(74 * 13)
                .filter(|&&v| v == UNKNOWN_PIXEL)
                .count(),
            74 * 13 - 3
        );
        let world = |m: &GridMap, c: CellIndex| m.cell_of(map.cell_centre(c)).unwrap();
        assert_eq!(
            back.probability(world(&back, CellIndex::new(-3, 4))),
            Some(1.0)
        );
        assert_eq!(
            back.probability(world(&back, CellIndex::new(70, -2))),
            Some(0.0)
        );
        assert_eq!(
            back.probability(world(&back, CellIndex::new(10, 10))),
            Some(1.0)
        );
        assert_eq!(back.probability(world(&back, CellIndex::new(0, 0))), None);
        let known = |m: &GridMap| {
            let (lo, (w, h)) = m.known_bounds().unwrap();
            (
                m.window(lo, w, h).iter().filter(|p| p.is_some()).count(),
                (w, h),
            )
        };
        assert_eq!(known(&back), known(&map));
    }

    #[test]
    fn scale_raw_and_negate_read_pixels_as_map_server_does() {
        let mut meta = parse_yaml(MAP_SAVER_YAML).unwrap();
        meta.mode = MapMode::Scale;
        // Occupancy 0.5 lies between 0.196 and 0.65.
        let p = pixel_probability(127, &meta).unwrap();
        assert!(
            (f64::from(p) - (0.50196 - 0.196) / (0.65 - 0.196)).abs() < 1e-3,
            "{p}"
        );
        meta.negate = true;
        assert_eq!(pixel_probability(255, &meta), Some(1.0));
        meta.mode = MapMode::Raw;
        meta.negate = false;
        assert_eq!(pixel_probability(100, &meta), Some(1.0));
        assert_eq!(pixel_probability(25, &meta), Some(0.25));
        assert_eq!(pixel_probability(255, &meta), None);
    }

    #[test]
    fn malformed_yaml_is_refused_with_the_line_and_the_problem() {
        let with = |from: &str, to: &str| MAP_SAVER_YAML.replace(from, to);
        let cases = [
            (with("resolution: 0.050000\n", ""), "missing key resolution"),
            (
                with("negate: 0", "negate: 0\nnegate: 1"),
                "negate is given twice",
            ),
            (
                with("0.050000", "fast"),
                "line 2: resolution is \"fast\", not a number",
            ),
            (with("0.050000", "NaN"), "resolution must be finite"),
            (with("0.050000", "-0.05"), "resolution must be 0.001..=10"),
            (with("0.050000", "1e9"), "resolution must be 0.001..=10"),
            (with(", 0.000000]", "]"), "origin has 2 values"),
            (with(", 0.000000]", ", 0.0"), "origin must be [x, y, yaw]"),
            (with("0.000000]", "1.57]"), "yaw not 0"),
            (with("[-1.000000", "[1e300"), "within 1e6"),
            (with("negate: 0", "negate: 2"), "expected 0 or 1"),
            (
                with("free_thresh: 0.196", "free_thresh: 0.7"),
                "free_thresh must be below",
            ),
            (
                with("occupied_thresh: 0.65", "occupied_thresh: 1.5"),
                "occupied_thresh must be 0..=1",
            ),
            (
                format!("{MAP_SAVER_YAML}mode: fancy\n"),
                "mode is \"fancy\"",
            ),
            (
                with("image: lab.pgm", "image: ''"),
                "image must name a file",
            ),
            (with("negate: 0", "negate 0"), "expected `key: value`"),
            (with("negate: 0", "negate:\n  deep: 1"), "nested values"),
        ];
        for (text, expected) in cases {
            let err = parse_yaml(&text).unwrap_err().to_string();
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
        }
        // Comments, quotes, a document marker and extra keys are fine.
        let fine = format!(
            "---\n# made elsewhere\n{}\nextra: 1\n",
            with("lab.pgm", "\"lab #1.pgm\"  # the image")
        );
        assert_eq!(parse_yaml(&fine).unwrap().image, "lab #1.pgm");
    }

    #[test]
    fn malformed_images_are_refused_before_anything_large_is_allocated() {
        let limits = MapFileLimits::default();
        let header = |h: &str, data: &[u8]| {
            let mut b = h.as_bytes().to_vec();
            b.extend_from_slice(data);
            b
        };
        let cases = [
            (b"\x89PNG\r\n".to_vec(), "not a binary PGM"),
            (b"P2\n1 1\n255\n0".to_vec(), "ASCII PGM (P2)"),
            (b"P5\n".to_vec(), "width is missing"),
            (header("P5\n3 x\n", b""), "height is missing"),
            (header("P5\n0 2\n255\n", b""), "size 0x2"),
            (header("P5\n99999 2\n255\n", b""), "size 99999x2"),
            (
                header("P5\n9999999999 2\n255\n", b""),
                "width is missing or not a number",
            ),
            (header("P5\n16000 16000\n255\n", b""), "image is too large"),
            (header("P5\n1 1\n0\n", b"\0"), "maximum value 0"),
            (header("P5\n1 1\n65535\n", b"\0\0"), "16-bit"),
            (header("P5\n2 2\n255\n", b"\0\0\0"), "3 data bytes for 2x2"),
            (header("P5\n1 1\n255\n", b"\0\0"), "2 data bytes for 1x1"),
            (header("P5\n1 1\n255", b""), "does not end in whitespace"),
        ];
        for (bytes, expected) in cases {
            let err = parse_pgm(&bytes, &limits).unwrap_err().to_string();
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
        }
        // A smaller maximum value is scaled up to 255.
        let pgm = parse_pgm(&header("P5 2 1 15 ", &[15, 0]), &limits).unwrap();
        assert_eq!(pgm.pixels, vec![255, 0]);
    }

    #[test]
    fn missing_and_oversized_files_are_named_in_the_error() {
        let dir = temp_dir("files");
        let yaml = dir.join("m.yaml");
        std::fs::write(&yaml, MAP_SAVER_YAML).unwrap();
        let err = load_map(&yaml, MapConfig::default(), &MapFileLimits::default()).unwrap_err();
        assert!(err.to_string().contains("lab.pgm"), "{err}");
        let tight = MapFileLimits {
            max_yaml_bytes: 10,
            ..MapFileLimits::default()
        };
        let err = load_map(&yaml, MapConfig::default(), &tight).unwrap_err();
        assert!(err.to_string().contains("YAML file is too large"), "{err}");
        let err = load_map(
            &dir.join("none.yaml"),
            MapConfig::default(),
            &MapFileLimits::default(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("none.yaml"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mangled_map_files_give_errors_not_panics() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        let limits = MapFileLimits {
            max_side_px: 64,
            max_pixels: 4096,
            ..MapFileLimits::default()
        };
        let (yaml, pgm) = (MAP_SAVER_YAML.as_bytes().to_vec(), map_saver_pgm());
        let mut accepted = 0;
        for round in 0..4000 {
            let mut y = yaml.clone();
            let mut p = pgm.clone();
            let target = if round % 2 == 0 { &mut y } else { &mut p };
            for _ in 0..rng.random_range(1..4) {
                let i = rng.random_range(0..target.len());
                match rng.random_range(0..3) {
                    0 => target[i] = rng.random(),
                    1 => target.truncate(i),
                    _ => target.insert(i, rng.random()),
                }
                if target.is_empty() {
                    break;
                }
            }
            let Ok(text) = std::str::from_utf8(&y) else {
                continue;
            };
            let (Ok(meta), Ok(image)) = (parse_yaml(text), parse_pgm(&p, &limits)) else {
                continue;
            };
            if map_from_image(&image, &meta, MapConfig::default()).is_ok() {
                accepted += 1;
            }
        }
        // Some mutations are harmless (a changed pixel value, a digit of the origin).
        assert!(accepted > 0);
    }
}

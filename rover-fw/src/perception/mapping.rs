//! Putting one frame's detections on the map (thesis 6.2.2-6.2.4).
//!
//! Before projection, runs of consecutive obstacle cells up an image column are
//! weakened (thesis 6.2.3, Figures 6.9-6.10): from one camera a tall obstacle and a
//! long flat one look the same, so only the nearest cell of a run is taken at its
//! word and each cell further up the run is pulled towards "uncertain". The
//! figure's curve is not in the text; the rule here is `p' = floor + (p - floor) x
//! decay^k` for the k-th cell after the first, which keeps the cells obstacles
//! while letting later views clear them quickly.
//!
//! The frame then goes on the map map-cell by map-cell: every cell of the ground
//! footprint within range is projected into the image (the inverse of eqs.
//! 6.1-6.7), and the image cell it falls in is one eq. 6.8 measurement for it. Each
//! map cell so gets exactly one measurement per camera and frame, near or far. The
//! two cameras are done one after the other (thesis 6.2.4).

use crate::nav::{Point, Pose};

use super::camera::{CameraView, PanTilt, StereoRig};
use super::detector::CellProbabilities;
use super::grid_map::{GridMap, MapError};

/// The consecutive-cell adjustment of thesis 6.2.3.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunAdjustment {
    /// A cell at or above this probability continues a run.
    pub threshold: f32,
    /// Factor per cell along the run (1 turns the adjustment off).
    pub decay: f32,
    /// Value the run's far cells tend to.
    pub floor: f32,
}

impl Default for RunAdjustment {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            decay: 0.7,
            floor: 0.5,
        }
    }
}

/// How frames go on the map.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MappingConfig {
    /// Ground beyond this distance from the camera is not mapped, metres (far cells
    /// cover much ground and little is known of them).
    pub max_range_m: f64,
    /// Consecutive-cell adjustment.
    pub adjustment: RunAdjustment,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            max_range_m: 3.0,
            adjustment: RunAdjustment::default(),
        }
    }
}

/// Weakens runs of obstacle cells up each image column (thesis 6.2.3). Rows are
/// walked from the bottom of the image (nearest ground) up: the first obstacle cell
/// of a run is taken at its word and every cell further up the run is pulled towards
/// `floor` by `decay` per cell. A run goes on across up to `bridge_cells` cells below
/// the threshold (0: the thesis's rule, any such cell ends it); each cell skipped
/// still counts one `decay`.
pub fn adjust_consecutive(
    cells: &mut CellProbabilities,
    adjustment: &RunAdjustment,
    bridge_cells: usize,
) {
    let RunAdjustment {
        threshold,
        decay,
        floor,
    } = *adjustment;
    for col in 0..cells.cols {
        let mut factor = 1.0f32;
        let mut in_run = false;
        let mut gap = 0;
        for row in (0..cells.rows).rev() {
            let p = &mut cells.probabilities[row * cells.cols + col];
            if *p < threshold {
                gap += 1;
                if gap > bridge_cells {
                    in_run = false;
                }
                continue;
            }
            factor = if in_run {
                factor * decay.powi(gap as i32 + 1)
            } else {
                1.0
            };
            in_run = true;
            gap = 0;
            if *p > floor {
                *p = floor + (*p - floor) * factor;
            }
        }
    }
}

/// Updates `map` with one camera's cell probabilities seen through `view`; returns
/// the number of map cells updated.
pub fn integrate_view(
    map: &mut GridMap,
    view: &CameraView,
    cells: &CellProbabilities,
    max_range_m: f64,
) -> Result<usize, MapError> {
    let foot = view.ground_origin();
    let Some((lo, hi)) = footprint_bounds(view, max_range_m) else {
        return Ok(0);
    };
    let (Some(c0), Some(c1)) = (map.cell_of(lo), map.cell_of(hi)) else {
        return Ok(0);
    };
    let range2 = max_range_m * max_range_m;
    let mut updated = 0;
    for y in c0.y..=c1.y {
        for x in c0.x..=c1.x {
            let cell = super::grid_map::CellIndex::new(x, y);
            let centre = map.cell_centre(cell);
            let (dx, dy) = (centre.x - foot.x, centre.y - foot.y);
            if dx * dx + dy * dy > range2 {
                continue;
            }
            let Some((col, row)) = view.pixel_of(centre) else {
                continue;
            };
            if let Some(p) = cells.at_pixel(col, row) {
                map.update(cell, p)?;
                updated += 1;
            }
        }
    }
    Ok(updated)
}

/// A box holding the camera's ground footprint cut at `max_range_m`: the image
/// border projected (rays that miss the ground or go too far are cut at the range),
/// plus the focal point's foot. `None` for a range that is not positive and finite.
fn footprint_bounds(view: &CameraView, max_range_m: f64) -> Option<(Point, Point)> {
    if !(max_range_m.is_finite() && max_range_m > 0.0) {
        return None;
    }
    let foot = view.ground_origin();
    let (w, h) = view.image_size();
    let mut lo = foot;
    let mut hi = foot;
    const STEPS: usize = 16;
    let border = (0..=STEPS).flat_map(|i| {
        let t = i as f64 / STEPS as f64;
        [(t * w, 0.0), (t * w, h), (0.0, t * h), (w, t * h)]
    });
    for (col, row) in border {
        let u = view.ray(col - w / 2.0, h / 2.0 - row);
        let flat = u.x.hypot(u.y);
        let reach = match view.ground_point(col, row) {
            Some(g) => foot.distance_to(g).min(max_range_m),
            None => max_range_m,
        };
        if flat > 1e-12 {
            let p = Point::new(foot.x + u.x / flat * reach, foot.y + u.y / flat * reach);
            lo = Point::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point::new(hi.x.max(p.x), hi.y.max(p.y));
        }
    }
    Some((lo, hi))
}

/// Puts both cameras' detections of one frame on the map: adjusts each as thesis
/// 6.2.3 says, then integrates the left and then the right view. Returns the map
/// cells updated.
pub fn integrate_frame(
    map: &mut GridMap,
    rig: &StereoRig,
    pose: Pose,
    pan_tilt: PanTilt,
    frames: [&CellProbabilities; 2],
    config: &MappingConfig,
) -> Result<usize, MapError> {
    let views = rig.views(pose, pan_tilt);
    let mut updated = 0;
    for (view, cells) in views.iter().zip(frames) {
        let mut cells = cells.clone();
        adjust_consecutive(&mut cells, &config.adjustment, 0);
        updated += integrate_view(map, view, &cells, config.max_range_m)?;
    }
    Ok(updated)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::features::CellSize;
    use crate::perception::grid_map::{CellIndex, MapConfig};
    use std::f64::consts::FRAC_PI_4;

    fn column(values: &[f32]) -> CellProbabilities {
        CellProbabilities {
            cols: 1,
            rows: values.len(),
            cell: CellSize::square(8),
            probabilities: values.to_vec(),
        }
    }

    #[test]
    fn a_run_of_obstacle_cells_is_weakened_beyond_its_nearest_cell() {
        // Rows top to bottom; the bottom three form a run, the top one a new run.
        let mut cells = column(&[0.9, 0.2, 0.9, 0.9, 0.9]);
        adjust_consecutive(&mut cells, &RunAdjustment::default(), 0);
        let p = &cells.probabilities;
        assert!(
            (p[4] - 0.9).abs() < 1e-6,
            "the nearest cell keeps its value"
        );
        assert!((p[3] - (0.5 + 0.4 * 0.7)).abs() < 1e-6);
        assert!((p[2] - (0.5 + 0.4 * 0.49)).abs() < 1e-6);
        assert!((p[1] - 0.2).abs() < 1e-6);
        assert!(
            (p[0] - 0.9).abs() < 1e-6,
            "a new run starts at full strength"
        );
        let off = RunAdjustment {
            decay: 1.0,
            ..RunAdjustment::default()
        };
        let mut same = column(&[0.9, 0.9]);
        adjust_consecutive(&mut same, &off, 0);
        assert_eq!(same.probabilities, vec![0.9, 0.9]);
    }

    /// A 640x480 camera 1 m up at 45 degrees, cut into 32 px cells with the lower
    /// half of the image an obstacle.
    fn scene() -> (StereoRig, CellProbabilities) {
        let mount = crate::perception::camera::CameraMount {
            pan_axis_forward_m: 0.0,
            pan_axis_left_m: 0.0,
            height_m: 1.0,
            lateral_offset_m: 0.0,
            focal_px: 500.0,
            image_width_px: 640,
            image_height_px: 480,
        };
        let (cols, rows) = (20, 15);
        let probabilities = (0..rows * cols)
            .map(|i| if i / cols >= 8 { 1.0 } else { 0.0 })
            .collect();
        let cells = CellProbabilities {
            cols,
            rows,
            cell: CellSize::square(32),
            probabilities,
        };
        (
            StereoRig {
                left: mount,
                right: mount,
            },
            cells,
        )
    }

    #[test]
    fn a_frame_marks_the_ground_the_camera_sees_and_leaves_the_rest_unknown() {
        let (rig, cells) = scene();
        let mut map = GridMap::new(MapConfig::default()).unwrap();
        let pan_tilt = PanTilt {
            pan_rad: 0.0,
            tilt_from_vertical_rad: FRAC_PI_4,
        };
        let view = CameraView::new(&rig.left, pan_tilt, Pose::default());
        let n = integrate_view(&mut map, &view, &cells, 3.0).unwrap();
        assert!(n > 100, "{n}");
        // The image centre row (240) sees 1 m ahead; rows from 256 down (the
        // obstacle half) see the ground nearer than 1 / tan(45 + atan(16/500)).
        let near = 1.0 / (FRAC_PI_4 + (16.0f64 / 500.0).atan()).tan();
        let at = |x: f64| map.probability(map.cell_of(Point::new(x, 0.0)).unwrap());
        assert_eq!(at(near - 0.1), Some(1.0));
        assert_eq!(at(1.3), Some(0.0));
        assert_eq!(at(-0.5), None, "behind the camera is never seen");
        assert_eq!(at(3.5), None, "beyond the range is not mapped");
        assert_eq!(map.probability(CellIndex::new(0, 100)), None);
    }

    #[test]
    fn both_cameras_update_the_cells_they_both_see() {
        let (rig, cells) = scene();
        let pan_tilt = PanTilt {
            pan_rad: 0.0,
            tilt_from_vertical_rad: FRAC_PI_4,
        };
        let config = MappingConfig {
            adjustment: RunAdjustment {
                decay: 1.0,
                ..RunAdjustment::default()
            },
            ..MappingConfig::default()
        };
        let mut map = GridMap::new(MapConfig::default()).unwrap();
        let one = {
            let view = CameraView::new(&rig.left, pan_tilt, Pose::default());
            integrate_view(&mut map, &view, &cells, config.max_range_m).unwrap()
        };
        let mut map = GridMap::new(MapConfig::default()).unwrap();
        let both = integrate_frame(
            &mut map,
            &rig,
            Pose::default(),
            pan_tilt,
            [&cells, &cells],
            &config,
        )
        .unwrap();
        assert_eq!(both, 2 * one);
    }
}

//! Projecting camera pixels on the ground (thesis 6.2.2, eqs. 6.1-6.7, Figures 6.7-6.8).
//!
//! A pixel's ray leaves the focal point in the direction `R_pan x R_tilt x R_image x
//! (x_pixel, y_image, -f)` (eqs. 6.1, 6.2, 6.4, 6.5), which is the vector `u` of eq.
//! 6.6; the ground point is where the line of eq. 6.7 meets the plane z = 0. Two
//! signs in the printed equations are corrected here: eq. 6.1's lower-left entry is
//! `+sin(sigma)` (a rotation), and the z row of eq. 6.6 is `-f sin(pi/2 - alpha)`
//! (the cos(sigma) factor there would make the depression depend on the pan).
//!
//! Conventions: `x_pixel` is to the right of the image centre and `y_image` up from
//! it (image rows grow downwards, so `y_image = height / 2 - row`); the tilt `alpha`
//! is measured from the vertical (pi/2 looks at the horizon); the global pan
//! `sigma` is the camera's pan plus the rover's heading, CCW positive. The focal
//! point sits on the pan-tilt unit at the camera's offset from the pan axis; both
//! stereo cameras are projected the same way with their own offsets (thesis 6.2.4).

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::nav::{Point, Pose};

/// Where a camera is on the rover and what its image is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraMount {
    /// Pan axis, metres ahead of the rover's reference point.
    pub pan_axis_forward_m: f64,
    /// Pan axis, metres to the left of the rover's reference point.
    pub pan_axis_left_m: f64,
    /// Focal point height above the ground, metres (thesis h).
    pub height_m: f64,
    /// Focal point offset from the pan axis, metres to the left at zero pan
    /// (positive for the left camera of the pair, negative for the right).
    pub lateral_offset_m: f64,
    /// Focal length, pixels (thesis f).
    pub focal_px: f64,
    /// Image width, pixels.
    pub image_width_px: usize,
    /// Image height, pixels.
    pub image_height_px: usize,
}

/// The pan-tilt unit's angles.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PanTilt {
    /// Pan relative to the rover's heading, radians, CCW positive.
    pub pan_rad: f64,
    /// Tilt from the vertical, radians (thesis alpha; 0 looks straight down).
    pub tilt_from_vertical_rad: f64,
}

/// Why a camera mount was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CameraError {
    /// A value is not finite or outside its range.
    Invalid {
        /// The field.
        key: &'static str,
        /// Its range.
        range: &'static str,
    },
}

impl core::fmt::Display for CameraError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Invalid { key, range } => write!(f, "camera {key} must be {range}"),
        }
    }
}

impl core::error::Error for CameraError {}

impl CameraMount {
    /// Checks every value (one row per field).
    pub fn validate(&self) -> Result<(), CameraError> {
        let finite = |v: f64| v.is_finite() && v.abs() < 100.0;
        let rows: [(&'static str, bool, &'static str); 7] = [
            (
                "pan_axis_forward_m",
                finite(self.pan_axis_forward_m),
                "finite, under 100 m",
            ),
            (
                "pan_axis_left_m",
                finite(self.pan_axis_left_m),
                "finite, under 100 m",
            ),
            (
                "height_m",
                finite(self.height_m) && self.height_m > 0.0,
                "above 0, under 100 m",
            ),
            (
                "lateral_offset_m",
                finite(self.lateral_offset_m),
                "finite, under 100 m",
            ),
            (
                "focal_px",
                self.focal_px.is_finite() && self.focal_px > 0.0 && self.focal_px < 1e6,
                "in (0, 1e6) pixels",
            ),
            (
                "image_width_px",
                (1..=8192).contains(&self.image_width_px),
                "1..=8192",
            ),
            (
                "image_height_px",
                (1..=8192).contains(&self.image_height_px),
                "1..=8192",
            ),
        ];
        match rows.into_iter().find(|(_, ok, _)| !ok) {
            Some((key, _, range)) => Err(CameraError::Invalid { key, range }),
            None => Ok(()),
        }
    }
}

/// The rover's stereo pair on its pan-tilt unit (thesis 6.2.4: two cameras, each
/// projected on its own; no stereo depth).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StereoRig {
    /// Left camera.
    pub left: CameraMount,
    /// Right camera.
    pub right: CameraMount,
}

impl Default for StereoRig {
    /// Assumed calibration (spec: the values are calibration): pan axis 0.15 m
    /// ahead of the reference point, focal points 0.60 m high and 0.12 m apart, a
    /// 60 degree horizontal field of view on 640x480 images.
    fn default() -> Self {
        let mount = |lateral_offset_m| CameraMount {
            pan_axis_forward_m: 0.15,
            pan_axis_left_m: 0.0,
            height_m: 0.60,
            lateral_offset_m,
            focal_px: 554.0,
            image_width_px: 640,
            image_height_px: 480,
        };
        Self {
            left: mount(0.06),
            right: mount(-0.06),
        }
    }
}

impl StereoRig {
    /// Both cameras seen from `pose` with the unit at `pan_tilt`: `[left, right]`.
    pub fn views(&self, pose: Pose, pan_tilt: PanTilt) -> [CameraView; 2] {
        [
            CameraView::new(&self.left, pan_tilt, pose),
            CameraView::new(&self.right, pan_tilt, pose),
        ]
    }
}

/// One camera at one instant: its rotation and focal point in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// Image frame to map frame (eq. 6.5's rotation block).
    rotation: Matrix3<f64>,
    focal_point: Vector3<f64>,
    focal_px: f64,
    width: f64,
    height: f64,
}

/// Eq. 6.4: image axes (x right, y up, z out of the lens backwards) to the camera's
/// (x along the optical axis, y left, z up).
fn r_image() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
}

impl CameraView {
    /// The camera `mount` on a rover at `pose` with the pan-tilt unit at `pan_tilt`.
    pub fn new(mount: &CameraMount, pan_tilt: PanTilt, pose: Pose) -> Self {
        let sigma = pose.heading + pan_tilt.pan_rad; // global pan, thesis 6.2.2
        let depression = FRAC_PI_2 - pan_tilt.tilt_from_vertical_rad;
        let r_pan = Rotation3::from_axis_angle(&Vector3::z_axis(), sigma); // eq. 6.1
        let r_tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), depression); // eq. 6.2
        let rotation = r_pan.matrix() * r_tilt.matrix() * r_image(); // eq. 6.5
        let (sin_h, cos_h) = pose.heading.sin_cos();
        let (sin_s, cos_s) = sigma.sin_cos();
        let axis_x = pose.x + cos_h * mount.pan_axis_forward_m - sin_h * mount.pan_axis_left_m;
        let axis_y = pose.y + sin_h * mount.pan_axis_forward_m + cos_h * mount.pan_axis_left_m;
        let focal_point = Vector3::new(
            axis_x - sin_s * mount.lateral_offset_m,
            axis_y + cos_s * mount.lateral_offset_m,
            mount.height_m,
        );
        Self {
            rotation,
            focal_point,
            focal_px: mount.focal_px,
            width: mount.image_width_px as f64,
            height: mount.image_height_px as f64,
        }
    }

    /// The focal point in the map frame (x, y, height), metres.
    pub fn focal_point(&self) -> Vector3<f64> {
        self.focal_point
    }

    /// Image size (width, height), pixels.
    pub fn image_size(&self) -> (f64, f64) {
        (self.width, self.height)
    }

    /// The focal point's foot on the ground.
    pub fn ground_origin(&self) -> Point {
        Point::new(self.focal_point.x, self.focal_point.y)
    }

    /// Direction of the ray through the pixel at (`x_pixel`, `y_image`) from the
    /// image centre (eq. 6.6; not normalised).
    pub fn ray(&self, x_pixel: f64, y_image: f64) -> Vector3<f64> {
        self.rotation * Vector3::new(x_pixel, y_image, -self.focal_px)
    }

    /// Ground point seen at image position (`col`, `row`) (continuous, from the
    /// image's top-left corner; pixel (i, j)'s centre is (i + 0.5, j + 0.5)), or
    /// `None` when that ray does not go down to the ground.
    pub fn ground_point(&self, col: f64, row: f64) -> Option<Point> {
        let u = self.ray(col - self.width / 2.0, self.height / 2.0 - row);
        // Eq. 6.7 with z = 0: k along u from the focal point at height h.
        if u.z.is_nan() || u.z >= -1e-12 {
            return None;
        }
        let k = self.focal_point.z / -u.z;
        Some(Point::new(
            self.focal_point.x + k * u.x,
            self.focal_point.y + k * u.y,
        ))
    }

    /// Image position (`col`, `row`) where the ground point `ground` appears, or
    /// `None` when it is behind the camera or outside the image.
    pub fn pixel_of(&self, ground: Point) -> Option<(f64, f64)> {
        let v = Vector3::new(ground.x, ground.y, 0.0) - self.focal_point;
        // The rotation is orthonormal: its transpose takes a map vector back to the
        // image axes, (x_pixel, y_image, -f) times some scale.
        let image = self.rotation.transpose() * v;
        if image.z.is_nan() || image.z >= -1e-12 {
            return None;
        }
        let scale = self.focal_px / -image.z;
        let col = self.width / 2.0 + image.x * scale;
        let row = self.height / 2.0 - image.y * scale;
        let inside = (0.0..self.width).contains(&col) && (0.0..self.height).contains(&row);
        inside.then_some((col, row))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_4, PI};

    /// A 640x480 camera of focal length 500 px, 1 m above the rover's reference point.
    fn mount() -> CameraMount {
        CameraMount {
            pan_axis_forward_m: 0.0,
            pan_axis_left_m: 0.0,
            height_m: 1.0,
            lateral_offset_m: 0.0,
            focal_px: 500.0,
            image_width_px: 640,
            image_height_px: 480,
        }
    }

    fn close(p: Point, x: f64, y: f64) {
        assert!(
            (p.x - x).abs() < 1e-9 && (p.y - y).abs() < 1e-9,
            "{p:?} != ({x}, {y})"
        );
    }

    fn at(pan: f64, tilt: f64, pose: Pose) -> CameraView {
        let pan_tilt = PanTilt {
            pan_rad: pan,
            tilt_from_vertical_rad: tilt,
        };
        CameraView::new(&mount(), pan_tilt, pose)
    }

    #[test]
    fn the_image_centre_at_45_degrees_lands_one_height_ahead() {
        // Depression 45 degrees, h = 1: tan(45) = 1 m ahead.
        let view = at(0.0, FRAC_PI_4, Pose::default());
        close(view.ground_point(320.0, 240.0).unwrap(), 1.0, 0.0);
    }

    #[test]
    fn a_pixel_right_of_centre_lands_right_of_the_axis() {
        // u = 100 (0, -1, 0) + 500 (cos 45, 0, -sin 45) = (353.55, -100, -353.55);
        // k = 1 / 353.55: x = 1, y = -100 / 353.55 = -0.28284.
        let view = at(0.0, FRAC_PI_4, Pose::default());
        close(
            view.ground_point(420.0, 240.0).unwrap(),
            1.0,
            -100.0 / (500.0 * FRAC_PI_4.cos()),
        );
    }

    #[test]
    fn a_pixel_above_centre_looking_straight_down_lands_ahead() {
        // alpha = 0: the image's up axis is the rover's forward; 50 px up at f = 500 is
        // 0.1 rad of slope, 0.1 m ahead from 1 m up.
        let view = at(0.0, 0.0, Pose::default());
        close(view.ground_point(320.0, 190.0).unwrap(), 0.1, 0.0);
        close(view.ground_point(320.0, 240.0).unwrap(), 0.0, 0.0);
    }

    #[test]
    fn panning_left_a_quarter_turn_looks_along_y() {
        let view = at(PI / 2.0, FRAC_PI_4, Pose::default());
        close(view.ground_point(320.0, 240.0).unwrap(), 0.0, 1.0);
        // Right of the image is now +x (toward the rover's original forward).
        close(
            view.ground_point(420.0, 240.0).unwrap(),
            100.0 / (500.0 * FRAC_PI_4.cos()),
            1.0,
        );
    }

    #[test]
    fn pan_and_rover_heading_add_and_the_mount_offset_turns_with_the_rover() {
        // Tilt 60 degrees from vertical: depression 30, ground at h / tan 30 = 1.7321 m.
        let reach = 1.0 / (PI / 6.0).tan();
        let pose = Pose {
            x: 2.0,
            y: 3.0,
            heading: PI / 2.0,
        };
        let m = CameraMount {
            pan_axis_forward_m: 0.2,
            lateral_offset_m: 0.05,
            ..mount()
        };
        let pan_tilt = PanTilt {
            pan_rad: -PI / 4.0,
            tilt_from_vertical_rad: PI / 3.0,
        };
        let view = CameraView::new(&m, pan_tilt, pose);
        // Pan axis: 0.2 m along the heading (north) = (2, 3.2); global pan 45 degrees,
        // so the left offset 0.05 m points to 135 degrees.
        let s = (PI / 4.0).sin();
        let (fx, fy) = (2.0 - 0.05 * s, 3.2 + 0.05 * s);
        close(view.ground_origin(), fx, fy);
        close(
            view.ground_point(320.0, 240.0).unwrap(),
            fx + reach * s,
            fy + reach * s,
        );
    }

    #[test]
    fn rays_at_or_above_the_horizon_never_reach_the_ground() {
        let view = at(0.0, FRAC_PI_2, Pose::default());
        assert_eq!(view.ground_point(320.0, 240.0), None);
        assert_eq!(view.ground_point(320.0, 0.0), None);
        assert!(view.ground_point(320.0, 479.0).is_some());
    }

    #[test]
    fn a_ground_point_maps_back_to_its_pixel() {
        let pose = Pose {
            x: -1.0,
            y: 0.5,
            heading: 0.7,
        };
        let view = at(0.3, 0.9, pose);
        for (col, row) in [(10.5, 470.2), (320.0, 300.0), (600.0, 250.0)] {
            let g = view.ground_point(col, row).unwrap();
            let (c, r) = view.pixel_of(g).unwrap();
            assert!(
                (c - col).abs() < 1e-6 && (r - row).abs() < 1e-6,
                "{col},{row} -> {c},{r}"
            );
        }
        // Behind the camera.
        let behind = Point::new(
            pose.x - 3.0 * pose.heading.cos(),
            pose.y - 3.0 * pose.heading.sin(),
        );
        assert_eq!(view.pixel_of(behind), None);
    }

    #[test]
    fn the_two_cameras_of_the_pair_see_the_same_spot_from_either_side() {
        let rig = StereoRig::default();
        let tilt = PanTilt {
            pan_rad: 0.0,
            tilt_from_vertical_rad: 1.0,
        };
        let [left, right] = rig.views(Pose::default(), tilt);
        let (l, r) = (
            left.ground_point(320.0, 240.0).unwrap(),
            right.ground_point(320.0, 240.0).unwrap(),
        );
        assert!((l.x - r.x).abs() < 1e-12 && (l.y - r.y - 0.12).abs() < 1e-12);
        rig.left.validate().unwrap();
        let bad = CameraMount {
            height_m: 0.0,
            ..rig.left
        };
        assert_eq!(
            bad.validate().unwrap_err().to_string(),
            "camera height_m must be above 0, under 100 m"
        );
    }
}

//! The stereo pair on the pan-tilt unit: 640x480 RGB frames of the ground and the
//! objects, ray-cast from the true pose, with slowly varying light and sensor noise.
//!
//! Camera pose: the pan-tilt axes sit `forward_m` ahead of the rover centre at
//! `height_m`; pan = (p7 - 128) / 1.411 degrees (positive left), tilt =
//! `tilt_neutral_deg` + (p8 - 128) / 1.411 degrees (positive up). The left camera is
//! `baseline_m / 2` to the left of the axes, the right one as far to the right.
//! Pinhole model, principal point at the image centre, no distortion.
//!
//! Alongside the colours the renderer can give the object each pixel's ray hit
//! first ([`ObjectMask`]): what the image shows, from the geometry itself, for
//! labelling frames without guessing from colour.

use std::io::Write;
use std::path::Path;

use crate::world::config::{GroundConfig, ObjectKind, ObstacleObject, World};
use crate::world::truth::GroundTruth;

/// Which camera of the pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraSide {
    /// The left camera.
    Left,
    /// The right camera.
    Right,
}

/// An 8-bit RGB image, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes, R G B per pixel.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The pixel at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Writes a binary PPM (P6).
    pub fn write_ppm(&self, path: &Path) -> std::io::Result<()> {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        write!(f, "P6\n{} {}\n255\n", self.width, self.height)?;
        f.write_all(&self.rgb)?;
        f.flush()
    }
}

/// Which object each pixel shows, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectMask {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Per pixel 0 for the ground or sky, or 1 + the index of the object in
    /// `World::objects` (a world has at most 256, so it fits).
    pub ids: Vec<u16>,
}

impl ObjectMask {
    /// The object the pixel at column `x`, row `y` shows, if any.
    pub fn object_at(&self, x: u32, y: u32) -> Option<usize> {
        let id = self.ids[y as usize * self.width as usize + x as usize];
        id.checked_sub(1).map(usize::from)
    }
}

type V3 = [f64; 3];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, k: f64) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A cheap deterministic hash to [0, 1) for texture and noise.
fn hash01(a: u64, b: u64, c: u64) -> f64 {
    let mut h = a.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ c.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Nearest hit of a ray with an object: distance and surface normal.
fn hit(o: &ObstacleObject, origin: V3, d: V3) -> Option<(f64, V3)> {
    match o.kind {
        ObjectKind::Ball => {
            let c = [o.x, o.y, o.radius_m];
            let oc = add(origin, scale(c, -1.0));
            let (b, cc) = (dot(oc, d), dot(oc, oc) - o.radius_m * o.radius_m);
            let disc = b * b - dot(d, d) * cc;
            if disc < 0.0 {
                return None;
            }
            let t = (-b - disc.sqrt()) / dot(d, d);
            (t > 0.0).then(|| {
                let p = add(origin, scale(d, t));
                (t, scale(add(p, scale(c, -1.0)), 1.0 / o.radius_m))
            })
        }
        ObjectKind::Cup => {
            let (ox, oy) = (origin[0] - o.x, origin[1] - o.y);
            let a = d[0] * d[0] + d[1] * d[1];
            let mut best: Option<(f64, V3)> = None;
            if a > 1e-12 {
                let b = ox * d[0] + oy * d[1];
                let disc = b * b - a * (ox * ox + oy * oy - o.radius_m * o.radius_m);
                if disc >= 0.0 {
                    let t = (-b - disc.sqrt()) / a;
                    let z = origin[2] + t * d[2];
                    if t > 0.0 && (0.0..=o.height_m).contains(&z) {
                        let n = [
                            (ox + t * d[0]) / o.radius_m,
                            (oy + t * d[1]) / o.radius_m,
                            0.0,
                        ];
                        best = Some((t, n));
                    }
                }
            }
            if d[2].abs() > 1e-12 {
                let t = (o.height_m - origin[2]) / d[2];
                let (px, py) = (ox + t * d[0], oy + t * d[1]);
                if t > 0.0
                    && px * px + py * py <= o.radius_m * o.radius_m
                    && best.is_none_or(|b| t < b.0)
                {
                    best = Some((t, [0.0, 0.0, 1.0]));
                }
            }
            best
        }
    }
}

/// Renders one camera's frame from the true pose.
pub fn render_camera(world: &World, truth: &GroundTruth, side: CameraSide, seed: u64) -> Image {
    render_camera_with_mask(world, truth, side, seed).0
}

/// Renders one camera's frame from the true pose, with the object each pixel shows.
pub fn render_camera_with_mask(
    world: &World,
    truth: &GroundTruth,
    side: CameraSide,
    seed: u64,
) -> (Image, ObjectMask) {
    let cam = &world.camera;
    let per_deg = world.rover.steer_counts_per_degree;
    let pan = truth.heading + ((truth.pan_position - 128.0) / per_deg).to_radians();
    let tilt = (cam.tilt_neutral_deg + (truth.tilt_position - 128.0) / per_deg).to_radians();
    let (sh, ch) = truth.heading.sin_cos();
    let f = [pan.cos() * tilt.cos(), pan.sin() * tilt.cos(), tilt.sin()];
    let l = [-pan.sin(), pan.cos(), 0.0];
    let u = cross(f, l);
    let offset = match side {
        CameraSide::Left => cam.baseline_m / 2.0,
        CameraSide::Right => -cam.baseline_m / 2.0,
    };
    let base = [
        truth.x + cam.forward_m * ch,
        truth.y + cam.forward_m * sh,
        cam.height_m,
    ];
    let origin = add(base, scale(l, offset));
    let light = &cam.lighting;
    let bright = light.brightness
        * (1.0
            + 0.5
                * light.variation
                * (std::f64::consts::TAU * truth.t_s / light.period_s.max(1e-3)).sin());
    let (az, el) = (
        light.sun_azimuth_deg.to_radians(),
        light.sun_elevation_deg.to_radians(),
    );
    let sun = [az.cos() * el.cos(), az.sin() * el.cos(), el.sin()];
    let frame_id = (truth.t_s * 1000.0) as u64 ^ (side as u64) << 40;
    let (w, h) = (cam.width, cam.height);
    let (cx, cy) = (f64::from(w) / 2.0, f64::from(h) / 2.0);
    let mut rgb = Vec::with_capacity(w as usize * h as usize * 3);
    let mut ids = Vec::with_capacity(w as usize * h as usize);
    for j in 0..h {
        for i in 0..w {
            let d = add(
                f,
                add(
                    scale(l, (cx - f64::from(i) - 0.5) / cam.focal_px),
                    scale(u, (cy - f64::from(j) - 0.5) / cam.focal_px),
                ),
            );
            let mut colour = shade_background(&world.ground, origin, d, bright);
            let mut nearest = f64::INFINITY;
            if d[2] < 0.0 {
                nearest = -origin[2] / d[2];
            }
            let mut id = 0u16;
            for (k, o) in world.objects.iter().enumerate() {
                if let Some((t, n)) = hit(o, origin, d)
                    && t < nearest
                {
                    nearest = t;
                    // Validation keeps a world to 256 objects.
                    id = u16::try_from(k + 1).unwrap_or(u16::MAX);
                    // Half the light is diffuse sky, half direct sun (Lambert).
                    let lambert = 0.5 + 0.5 * dot(n, sun).max(0.0);
                    colour = o.color.map(|c| f64::from(c) * lambert * bright);
                }
            }
            let idx = u64::from(j) * u64::from(w) + u64::from(i);
            let noise = (hash01(seed, frame_id, idx) - 0.5) * light.pixel_noise * 3.46;
            rgb.extend(colour.map(|c| (c + noise).round().clamp(0.0, 255.0) as u8));
            ids.push(id);
        }
    }
    let image = Image {
        width: w,
        height: h,
        rgb,
    };
    let mask = ObjectMask {
        width: w,
        height: h,
        ids,
    };
    (image, mask)
}

/// Sky above the horizon; the textured ground below.
fn shade_background(ground: &GroundConfig, origin: V3, d: V3, bright: f64) -> [f64; 3] {
    if d[2] >= 0.0 {
        let k = (d[2] / (d[2] + 0.3)).clamp(0.0, 1.0);
        return [170.0 + 40.0 * k, 195.0 + 30.0 * k, 235.0].map(|c| c * bright.min(1.2));
    }
    let t = -origin[2] / d[2];
    let (gx, gy) = (origin[0] + t * d[0], origin[1] + t * d[1]);
    // Coarse patches and fine grain (10 cm and 2 cm by default), so stereo
    // matching has texture.
    let cell = |size: f64, at: f64| (at / size).floor() as i64 as u64;
    let coarse = hash01(7, cell(ground.patch_m, gx), cell(ground.patch_m, gy));
    let fine = hash01(11, cell(ground.grain_m, gx), cell(ground.grain_m, gy));
    let k = 1.0 + ground.texture * (0.25 * (coarse - 0.5) + 0.15 * (fine - 0.5));
    ground.color.map(|c| f64::from(c) * k * bright)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::config::LightingConfig;
    use crate::world::rover::RoverWorld;

    /// Orange: red well above green, green well above blue (not the sand, not a red cup).
    fn orange([r, g, b]: [u8; 3]) -> bool {
        let (r, g, b) = (u32::from(r), u32::from(g), u32::from(b));
        r > 80 && g * 10 > r * 3 && g * 10 < r * 7 && b * 4 < g
    }

    fn still_world() -> World {
        let mut w = World::default();
        w.camera.lighting = LightingConfig {
            variation: 0.0,
            pixel_noise: 0.0,
            ..LightingConfig::default()
        };
        w
    }

    #[test]
    fn the_beacon_ball_dead_ahead_is_orange_in_the_image_centre() {
        let mut world = still_world();
        world.objects.retain(|o| o.kind == ObjectKind::Ball);
        world.objects[0].x = 1.2;
        // Aim at the ball's centre: 1.1 m ahead of the pan-tilt axes, 0.35 m below them.
        world.camera.tilt_neutral_deg = -(0.35f64 / 1.1).atan().to_degrees();
        let truth = RoverWorld::new(&world, 1).truth();
        let img = render_camera(&world, &truth, CameraSide::Left, 1);
        assert_eq!(
            (img.width, img.height, img.rgb.len()),
            (640, 480, 640 * 480 * 3)
        );
        // The left camera sits 6 cm left, so the ball is 500 * 0.06 / 1.15 = 26 px right.
        let centre = img.pixel(320 + 26, 240);
        assert!(orange(centre), "centre pixel {centre:?}");
        assert!(!orange(img.pixel(346, 20)) && !orange(img.pixel(20, 470)));
    }

    #[test]
    fn the_left_camera_sees_an_object_further_right_than_the_right_camera() {
        let mut world = still_world();
        world.objects.retain(|o| o.kind == ObjectKind::Ball);
        world.objects[0].x = 1.0;
        world.camera.tilt_neutral_deg = -(0.35f64 / 0.9).atan().to_degrees();
        let truth = RoverWorld::new(&world, 1).truth();
        let orange_centre = |img: &Image| {
            let xs: Vec<u32> = (0..640).filter(|&x| orange(img.pixel(x, 240))).collect();
            xs.iter().sum::<u32>() as f64 / xs.len().max(1) as f64
        };
        let left = orange_centre(&render_camera(&world, &truth, CameraSide::Left, 1));
        let right = orange_centre(&render_camera(&world, &truth, CameraSide::Right, 1));
        // Disparity = focal * baseline / depth = 500 * 0.12 / ~0.9 m, about 67 pixels.
        assert!(
            left - right > 40.0 && left - right < 90.0,
            "left {left}, right {right}"
        );
    }

    #[test]
    fn lighting_varies_over_time() {
        let world = World::empty();
        let mut truth = RoverWorld::new(&world, 1).truth();
        let mean = |t: &GroundTruth| {
            render_camera(&world, t, CameraSide::Left, 1)
                .rgb
                .iter()
                .map(|&v| f64::from(v))
                .sum::<f64>()
        };
        truth.t_s = 15.0;
        let bright = mean(&truth);
        truth.t_s = 45.0;
        let dark = mean(&truth);
        assert!(bright > dark * 1.2, "{bright} vs {dark}");
    }
}

//! Random scenes for the dataset: a base world's rover and camera in front of
//! objects of random kind, size, colour and place, on ground of random colour and
//! texture, under random light, with the pan-tilt unit pointed a little aside.
//!
//! Frame `index` of seed `seed` is drawn from its own ChaCha stream, so it is the
//! same whatever number of frames is asked for.

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::world::config::{GroundConfig, LightingConfig, ObjectKind, ObstacleObject, World};
use crate::world::rover::RoverWorld;
use crate::world::truth::GroundTruth;

/// Most objects in one scene.
const MAX_SCENE_OBJECTS: usize = 6;
/// Nearest and farthest an object is placed from the camera, metres.
const OBJECT_RANGE_M: (f64, f64) = (0.5, 4.0);
/// Times a new object's place is drawn again when it overlaps one already placed.
const PLACE_ATTEMPTS: usize = 8;
/// Pan and tilt of the pan-tilt unit away from neutral, degrees, at most.
const PAN_DEG: f64 = 20.0;
const TILT_DEG: (f64, f64) = (-15.0, 10.0);
/// Ground colours the scenes start from before a random shift: sand, concrete,
/// dark soil, grass, red earth.
const GROUND_BASES: [[f64; 3]; 5] = [
    [150.0, 135.0, 110.0],
    [130.0, 130.0, 128.0],
    [90.0, 70.0, 55.0],
    [80.0, 110.0, 60.0],
    [140.0, 90.0, 70.0],
];

/// One scene: the world to render and the truth (the pose and pan-tilt) to render
/// it from, and the seed of the frame's sensor noise.
#[derive(Debug, Clone)]
pub(crate) struct Scene {
    pub world: World,
    pub truth: GroundTruth,
    pub noise_seed: u64,
}

/// Scene `index` of `seed` on `base`'s rover and camera.
pub(crate) fn scene(base: &World, seed: u64, index: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    let mut world = base.clone();
    world.start = Default::default();
    world.camera.lighting = lighting(&mut rng);
    world.ground = ground(&mut rng);
    let pan_deg = rng.random_range(-PAN_DEG..=PAN_DEG);
    let tilt_deg = rng.random_range(TILT_DEG.0..=TILT_DEG.1);
    let half_fov = (f64::from(world.camera.width) / 2.0 / world.camera.focal_px).atan() + 0.1;
    world.objects = objects(
        &mut rng,
        world.camera.forward_m,
        pan_deg.to_radians(),
        half_fov,
    );
    let mut truth = RoverWorld::new(&world, seed).truth();
    let per_deg = world.rover.steer_counts_per_degree;
    truth.pan_position = 128.0 + pan_deg * per_deg;
    truth.tilt_position = 128.0 + tilt_deg * per_deg;
    Scene {
        world,
        truth,
        noise_seed: rng.next_u64(),
    }
}

/// Steady light (no change over time) of random strength and sun, and sensor noise.
fn lighting(rng: &mut ChaCha8Rng) -> LightingConfig {
    LightingConfig {
        brightness: rng.random_range(0.55..=1.35),
        variation: 0.0,
        period_s: 60.0,
        sun_azimuth_deg: rng.random_range(0.0..360.0),
        sun_elevation_deg: rng.random_range(10.0..=80.0),
        pixel_noise: rng.random_range(0.0..=6.0),
    }
}

/// One of the ground bases shifted by up to 25 levels a channel, with patches and
/// grain of random size and strength.
fn ground(rng: &mut ChaCha8Rng) -> GroundConfig {
    let base = GROUND_BASES[rng.random_range(0..GROUND_BASES.len())];
    GroundConfig {
        color: base.map(|c| {
            (c + rng.random_range(-25.0..=25.0))
                .round()
                .clamp(0.0, 255.0) as u8
        }),
        patch_m: rng.random_range(0.03..=0.3),
        grain_m: rng.random_range(0.005..=0.05),
        texture: rng.random_range(0.2..=2.0),
    }
}

/// Up to [`MAX_SCENE_OBJECTS`] objects in view of a camera `forward_m` ahead of the
/// origin panned `pan` radians, within `half_fov` of its axis, none overlapping.
fn objects(rng: &mut ChaCha8Rng, forward_m: f64, pan: f64, half_fov: f64) -> Vec<ObstacleObject> {
    let n = rng.random_range(0..=MAX_SCENE_OBJECTS);
    let mut placed: Vec<ObstacleObject> = Vec::with_capacity(n);
    for _ in 0..n {
        let kind = if rng.random_bool(0.6) {
            ObjectKind::Cup
        } else {
            ObjectKind::Ball
        };
        let radius_m = rng.random_range(0.02..=0.15);
        let height_m = match kind {
            ObjectKind::Cup => rng.random_range(0.04..=0.35),
            ObjectKind::Ball => 0.0,
        };
        let color = [rng.random(), rng.random(), rng.random()];
        for _ in 0..PLACE_ATTEMPTS {
            let range = rng.random_range(OBJECT_RANGE_M.0..=OBJECT_RANGE_M.1);
            let bearing = pan + rng.random_range(-half_fov..=half_fov);
            let (x, y) = (forward_m + range * bearing.cos(), range * bearing.sin());
            let clear = placed
                .iter()
                .all(|o| (o.x - x).hypot(o.y - y) > o.radius_m + radius_m);
            if clear {
                placed.push(ObstacleObject {
                    kind,
                    x,
                    y,
                    radius_m,
                    height_m,
                    color,
                });
                break;
            }
        }
    }
    placed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_depends_on_its_seed_and_index_only_and_is_a_valid_world() {
        let base = World::default();
        let a = scene(&base, 7, 3);
        let b = scene(&base, 7, 3);
        assert_eq!(
            (&a.world, &a.truth, a.noise_seed),
            (&b.world, &b.truth, b.noise_seed)
        );
        assert_ne!(a.world, scene(&base, 7, 4).world);
        assert_ne!(a.world, scene(&base, 8, 3).world);
        for i in 0..200 {
            let s = scene(&base, 1, i);
            s.world.validate().expect("a scene is a valid world");
            assert!(s.world.objects.len() <= MAX_SCENE_OBJECTS);
        }
    }

    #[test]
    fn scenes_vary_in_objects_ground_and_light() {
        let base = World::default();
        let scenes: Vec<Scene> = (0..50).map(|i| scene(&base, 2, i)).collect();
        let distinct = |f: &dyn Fn(&Scene) -> String| {
            let mut v: Vec<String> = scenes.iter().map(f).collect();
            v.sort();
            v.dedup();
            v.len()
        };
        assert!(distinct(&|s| s.world.objects.len().to_string()) >= 5);
        assert!(distinct(&|s| format!("{:?}", s.world.ground.color)) >= 40);
        assert!(distinct(&|s| format!("{:.3}", s.world.camera.lighting.brightness)) >= 40);
        assert!(
            scenes
                .iter()
                .any(|s| s.world.objects.iter().any(|o| o.kind == ObjectKind::Ball))
        );
    }
}

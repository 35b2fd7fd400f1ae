//! Obstacle detection and map update timing, printed: the built-in model on
//! 640x480 frames (features, the frame-relative rewrite and the batched forward
//! pass, then the whole `detect`), and one frame of both cameras folded into a
//! grid map. Times are the thread's CPU time (the machine may be shared), in
//! milliseconds; the goal for detection is under 5 ms a frame on one core. Run
//! with `cargo bench -p rover-fw --bench perception_bench`.

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use rover_fw::nav::Pose;
use rover_fw::perception::{
    GridMap, MapConfig, MappingConfig, ObstacleModel, PanTilt, RgbImage, StereoRig,
    extract_features, integrate_frame,
};

use common::{cpu_ms, load_average, summary};

const WIDTH: usize = 640;
const HEIGHT: usize = 480;
const FRAMES: usize = 500;

/// A textured ground of random colour with a few uniform blobs: what the
/// detector's cost depends on is the pixel count, not the content.
fn frame(seed: u64) -> Vec<u8> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ground = [
        rng.random_range(60..200),
        rng.random_range(60..200),
        rng.random_range(40..160),
    ];
    let blobs: Vec<(usize, usize, usize, [i32; 3])> = (0..4)
        .map(|_| {
            let colour = [
                rng.random_range(0..255),
                rng.random_range(0..255),
                rng.random_range(0..255),
            ];
            let (x, y) = (rng.random_range(0..WIDTH), rng.random_range(0..HEIGHT));
            (x, y, rng.random_range(10..80), colour)
        })
        .collect();
    let mut data = vec![0u8; WIDTH * HEIGHT * 3];
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let blob = blobs
                .iter()
                .find(|(bx, by, r, _)| x.abs_diff(*bx).pow(2) + y.abs_diff(*by).pow(2) < r * r);
            let base = blob.map_or(ground, |b| b.3);
            for c in 0..3 {
                let v = base[c] + rng.random_range(-20..20);
                data[(y * WIDTH + x) * 3 + c] = v.clamp(0, 255) as u8;
            }
        }
    }
    data
}

fn main() {
    let model = ObstacleModel::builtin();
    let mut detector = model
        .detector()
        .expect("the built-in model's cells are valid");
    println!(
        "built-in model: {}x{} px cells, {} hidden, {:?} features",
        model.cell.width_px,
        model.cell.height_px,
        model.net.hidden(),
        model.features
    );
    println!("load {}", load_average());
    let frames: Vec<Vec<u8>> = (0..8).map(frame).collect();
    let image = |i: usize| RgbImage::new(WIDTH, HEIGHT, &frames[i % frames.len()]).unwrap();

    let (mut features, mut relative, mut forward, mut detect) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut probabilities = Vec::new();
    let mut last = None;
    for i in 0..FRAMES {
        let img = image(i);
        let (grid, ms) = cpu_ms(|| extract_features(&img, model.cell));
        let mut grid = grid.unwrap();
        features.push(ms);
        let ((), ms) = cpu_ms(|| model.features.apply(&mut grid.features));
        relative.push(ms);
        let ((), ms) = cpu_ms(|| model.net.forward_batch(&grid.features, &mut probabilities));
        forward.push(ms);
        let (cells, ms) = cpu_ms(|| detector.detect(&img));
        detect.push(ms);
        last = Some(cells.unwrap());
    }
    summary("features, 640x480 (1200 cells)", features);
    summary("frame-relative rewrite", relative);
    summary("forward pass, batched", forward);
    summary("detection 640x480, whole detect()", detect);

    let cells = last.expect("at least one frame was detected");
    let rig = StereoRig::default();
    let pan_tilt = PanTilt {
        pan_rad: 0.0,
        tilt_from_vertical_rad: 1.0,
    };
    let mut map = GridMap::new(MapConfig::default()).unwrap();
    let mut times = Vec::new();
    let mut updated = 0;
    for i in 0..FRAMES {
        let pose = Pose {
            x: 0.02 * i as f64,
            y: 0.01 * i as f64,
            heading: 0.003 * i as f64,
        };
        let (n, ms) = cpu_ms(|| {
            integrate_frame(
                &mut map,
                &rig,
                pose,
                pan_tilt,
                [&cells, &cells],
                &MappingConfig::default(),
            )
        });
        updated = n.unwrap();
        times.push(ms);
    }
    summary("map update, one frame of both cameras", times);
    println!(
        "  ({updated} map cells updated per frame, {} tiles allocated)",
        map.tile_count()
    );
    println!("load {}", load_average());
}

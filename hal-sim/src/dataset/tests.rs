use super::*;
use crate::world::config::{LightingConfig, ObjectKind, ObstacleObject};
use crate::world::rover::RoverWorld;

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hal-sim-ds-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A small camera, so a test renders quickly; the scenes are the same shape.
fn small_camera() -> World {
    let mut w = World::default();
    (w.camera.width, w.camera.height, w.camera.focal_px) = (160, 120, 125.0);
    w
}

fn options(name: &str, frames: u64, seed: u64) -> DatasetOptions {
    DatasetOptions {
        out: out_dir(name),
        frames,
        seed,
        cell_px: 8,
        world: small_camera(),
    }
}

/// Every file of a run, by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| {
            let e = e.expect("entry");
            let name = e.file_name().to_string_lossy().into_owned();
            (name, std::fs::read(e.path()).expect("read"))
        })
        .collect();
    out.sort();
    out
}

#[test]
fn two_runs_with_the_same_seed_write_identical_files_and_another_seed_does_not() {
    let runs = [
        ("same-a", 6, 11),
        ("same-b", 6, 11),
        ("other", 6, 12),
        ("fewer", 3, 11),
    ];
    let written: Vec<Vec<(String, Vec<u8>)>> = runs
        .iter()
        .map(|&(name, frames, seed)| {
            let opts = options(name, frames, seed);
            let summary = write_dataset(&opts).expect("dataset written");
            assert_eq!(summary.frames, frames);
            files(&opts.out)
        })
        .collect();
    assert_eq!(written[0].len(), 12, "a .ppm and a .json per frame");
    assert_eq!(written[0][0].0, "frame_0000.json");
    assert!(
        written[0] == written[1],
        "the same seed wrote different files"
    );
    assert!(
        written[0] != written[2],
        "another seed wrote the same files"
    );
    // A frame does not depend on how many were asked for.
    assert_eq!(&written[0][..6], &written[3][..]);
    for (name, ..) in runs {
        let _ = std::fs::remove_dir_all(out_dir(name));
    }
}

#[test]
fn the_files_are_a_p6_image_and_labels_of_the_documented_shape() {
    let opts = options("shape", 2, 5);
    let summary = write_dataset(&opts).expect("dataset written");
    assert_eq!(
        (summary.width, summary.height, summary.cells),
        (160, 120, 2 * 20 * 15)
    );
    let ppm = std::fs::read(opts.out.join("frame_0001.ppm")).expect("image");
    assert!(ppm.starts_with(b"P6\n160 120\n255\n"));
    assert_eq!(ppm.len(), 15 + 160 * 120 * 3);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(opts.out.join("frame_0001.json")).expect("labels"))
            .expect("JSON");
    assert_eq!(
        (
            &json["width"],
            &json["height"],
            &json["cell_px"],
            &json["cols"],
            &json["rows"]
        ),
        (&160.into(), &120.into(), &8.into(), &20.into(), &15.into())
    );
    let labels = json["labels"].as_array().expect("labels");
    assert_eq!(labels.len(), 300);
    assert!(labels.iter().all(|l| l == 0 || l == 1));
    let _ = std::fs::remove_dir_all(&opts.out);
}

/// A still world (no noise, steady light) with one red cup in view.
fn one_cup_world() -> World {
    let mut w = World::empty();
    w.camera.lighting = LightingConfig {
        variation: 0.0,
        pixel_noise: 0.0,
        ..LightingConfig::default()
    };
    w.objects = vec![ObstacleObject {
        kind: ObjectKind::Cup,
        x: 1.0,
        y: 0.1,
        radius_m: 0.12,
        height_m: 0.3,
        color: [220, 10, 10],
    }];
    w
}

#[test]
fn the_labels_of_a_one_object_world_match_the_mask_and_the_mask_matches_the_image() {
    let world = one_cup_world();
    let truth = RoverWorld::new(&world, 1).truth();
    let (image, mask) = render_camera_with_mask(&world, &truth, CameraSide::Left, 1);
    // The mask is where the image shows the cup: red there, sand and sky elsewhere.
    let mut cup_pixels = 0;
    for y in 0..image.height {
        for x in 0..image.width {
            let [r, g, b] = image.pixel(x, y).map(u32::from);
            let red = r > 3 * g.max(b);
            assert_eq!(
                mask.object_at(x, y) == Some(0),
                red,
                "pixel {x}, {y}: {r} {g} {b}"
            );
            cup_pixels += u32::from(red);
        }
    }
    assert!(cup_pixels > 5000, "the cup covers {cup_pixels} pixels");
    // Each cell's label is whether more than half its 256 pixels are the cup's.
    let labels = cell_labels(&mask, 16);
    assert_eq!((labels.cols, labels.rows), (40, 30));
    for row in 0..30 {
        for col in 0..40 {
            let covered = (0..16 * 16)
                .filter(|k| {
                    mask.object_at(col * 16 + k % 16, row * 16 + k / 16)
                        .is_some()
                })
                .count();
            assert_eq!(
                labels.at(col, row),
                u8::from(covered > 128),
                "cell {col}, {row}"
            );
        }
    }
    let obstacles = labels.labels.iter().filter(|&&l| l == 1).count();
    assert!(
        obstacles > 10 && obstacles < 1100,
        "{obstacles} obstacle cells"
    );
}

#[test]
fn out_of_range_options_are_refused_naming_the_option() {
    for (frames, cell_px, says) in [
        (0, 8, "--frames 0"),
        (MAX_FRAMES + 1, 8, "--frames 100001"),
        (1, 0, "--cell-px 0"),
        (1, 7, "--cell-px 7"),
        (1, 240, "--cell-px 240"),
    ] {
        let opts = DatasetOptions {
            frames,
            cell_px,
            ..options("bad", 1, 1)
        };
        let err = write_dataset(&opts).expect_err("refused").to_string();
        assert!(err.contains(says) && !err.contains('\n'), "{err}");
        assert!(
            !opts.out.exists(),
            "a refused run created {}",
            opts.out.display()
        );
    }
    let err = DatasetOptions {
        cell_px: 7,
        ..options("bad", 1, 1)
    }
    .validate()
    .expect_err("7 does not divide 160x120")
    .to_string();
    assert!(err.contains("1, 2, 4, 5, 8, 10, 20, 40"), "{err}");
}

#[test]
fn an_out_dir_that_already_holds_frames_or_is_a_file_is_refused() {
    let opts = options("twice", 1, 1);
    write_dataset(&opts).expect("first run");
    let err = write_dataset(&opts).expect_err("second run").to_string();
    assert!(
        err.contains("already holds") && err.contains("frame_0000"),
        "{err}"
    );
    let file = opts.out.join("not-a-dir");
    std::fs::write(&file, b"x").expect("write");
    let err = write_dataset(&DatasetOptions {
        out: file,
        ..opts.clone()
    })
    .expect_err("a file is not a directory")
    .to_string();
    assert!(err.contains("--out") && err.contains("not-a-dir"), "{err}");
    let _ = std::fs::remove_dir_all(&opts.out);
}

#[test]
fn frame_names_have_four_digits_and_a_fifth_past_ten_thousand_frames() {
    assert_eq!(frame_stem(0, 1), "frame_0000");
    assert_eq!(frame_stem(9999, 10_000), "frame_9999");
    assert_eq!(frame_stem(7, 10_001), "frame_00007");
    assert_eq!(frame_stem(99_999, MAX_FRAMES), "frame_99999");
}

use super::*;

/// A fresh, empty directory for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("frame-set-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// An 8x8 P6 frame whose 4 px cell `obstacle` is red and the rest grey.
fn frame(obstacle: usize) -> Vec<u8> {
    let mut bytes = b"P6\n8 8\n255\n".to_vec();
    for y in 0..8 {
        for x in 0..8 {
            let cell = (y / 4) * 2 + x / 4;
            bytes.extend_from_slice(if cell == obstacle {
                &[220, 30, 30]
            } else {
                &[110, 110, 100]
            });
        }
    }
    bytes
}

fn labels_json(obstacle: usize) -> String {
    let labels: Vec<u8> = (0..4).map(|c| u8::from(c == obstacle)).collect();
    format!(r#"{{"width":8,"height":8,"cell_px":4,"cols":2,"rows":2,"labels":{labels:?}}}"#)
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) {
    std::fs::write(dir.join(name), bytes).unwrap();
}

#[test]
fn frames_load_in_name_order_with_json_or_mask_labels() {
    let dir = temp_dir("good");
    write(&dir, "frame_0001.ppm", frame(3));
    write(&dir, "frame_0001.json", labels_json(3));
    write(&dir, "frame_0000.ppm", frame(0));
    write(&dir, "frame_0000.json", labels_json(0));
    // A per-cell mask: 2x2 pixels, cell (1, 0) an obstacle.
    write(&dir, "frame_0002.ppm", frame(1));
    write(&dir, "frame_0002.pgm", b"P5 2 2 255\n\0\xff\0\0");
    write(&dir, "notes.txt", "not a frame");
    let set = load_frame_set(&dir, None).unwrap();
    assert_eq!(set.cell, CellSize::square(4));
    let names: Vec<&str> = set.frames.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        ["frame_0000.ppm", "frame_0001.ppm", "frame_0002.ppm"]
    );
    assert_eq!((set.cells(), set.obstacle_cells()), (12, 3));
    for (frame, obstacle) in set.frames.iter().zip([0, 3, 1]) {
        for (cell, sample) in frame.samples.iter().enumerate() {
            assert_eq!(sample.obstacle, cell == obstacle, "{} {cell}", frame.name);
            // The red cell has the larger red mean.
            assert_eq!(sample.features[0] > 0.6, cell == obstacle);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_directory_without_frames_or_a_missing_one_is_refused_naming_it() {
    let dir = temp_dir("empty");
    let err = load_frame_set(&dir, None).unwrap_err().to_string();
    assert!(err.contains("holds no frame_*.ppm"), "{err}");
    let err = load_frame_set(&dir.join("nope"), None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cannot list frames") && err.contains("nope"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn labels_that_do_not_fit_the_image_or_the_run_are_refused_naming_the_file() {
    let with_labels =
        |json: &str| json.replace(r#""labels":[1, 0, 0, 0]"#, r#""labels":[1,0,0,0]"#);
    let good = with_labels(&labels_json(0));
    let cases = [
        (
            good.replace(r#""width":8"#, r#""width":16"#),
            "made for a 16x8 image",
        ),
        (
            good.replace(r#""cell_px":4"#, r#""cell_px":2"#),
            "does not cut a 8x8 image",
        ),
        (
            good.replace(r#""cell_px":4"#, r#""cell_px":0"#),
            "into 0 px cells",
        ),
        (
            good.replace(r#""cell_px":4"#, r#""cell_px":99999999999999"#),
            "into 99999999999999 px cells",
        ),
        (
            good.replace(r#""cols":2"#, r#""cols":3"#),
            "4 labels for cols = 3",
        ),
        (
            good.replace(r#""rows":2"#, r#""rows":9999999999999999999"#),
            "rows = 9999999999999999999",
        ),
        (good.replace("[1,0,0,0]", "[2,0,0,0]"), "label 2 is neither"),
        (
            good.replace("[1,0,0,0]", "[1,0,0]"),
            "3 labels for cols = 2",
        ),
        (good.replace('}', r#","extra":1}"#), "unknown field"),
        ("{".to_owned(), "not a label file"),
    ];
    for (json, expected) in cases {
        let dir = temp_dir("bad-labels");
        write(&dir, "frame_0000.ppm", frame(0));
        write(&dir, "frame_0000.json", &json);
        let err = load_frame_set(&dir, None).unwrap_err().to_string();
        assert!(err.contains(expected), "{expected:?} not in {err:?}");
        assert!(err.contains("frame_0000.json"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn frames_cut_into_other_cells_than_the_run_or_unlabelled_are_refused() {
    let dir = temp_dir("mixed");
    write(&dir, "frame_0000.ppm", frame(0));
    write(&dir, "frame_0000.json", labels_json(0));
    let err = load_frame_set(&dir, Some(8)).unwrap_err().to_string();
    assert!(
        err.contains("cells of 4 px, but the run uses 8 px"),
        "{err}"
    );
    // A second frame labelled in 2 px cells, after one in 4 px cells.
    write(&dir, "frame_0001.ppm", frame(0));
    let fine: Vec<u8> = vec![0; 16];
    write(
        &dir,
        "frame_0001.json",
        format!(r#"{{"width":8,"height":8,"cell_px":2,"cols":4,"rows":4,"labels":{fine:?}}}"#),
    );
    let err = load_frame_set(&dir, None).unwrap_err().to_string();
    assert!(err.contains("frame_0001.json: cells of 2 px"), "{err}");
    // A mask whose grid does not match the cells of the run.
    std::fs::remove_file(dir.join("frame_0001.json")).unwrap();
    write(&dir, "frame_0001.pgm", b"P5 3 3 255\n\0\0\0\0\0\0\0\0\0");
    let err = load_frame_set(&dir, None).unwrap_err().to_string();
    assert!(err.contains("a 3x3 cell grid does not cut"), "{err}");
    std::fs::remove_file(dir.join("frame_0001.pgm")).unwrap();
    let err = load_frame_set(&dir, None).unwrap_err().to_string();
    assert!(err.contains("frame_0001.ppm: no label file"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_broken_frame_image_is_refused_with_the_reason() {
    let dir = temp_dir("broken");
    write(&dir, "frame_0000.ppm", b"P6 8 8 255\n\x01\x02");
    write(&dir, "frame_0000.json", labels_json(0));
    let err = load_frame_set(&dir, None).unwrap_err().to_string();
    assert!(err.contains("2 data bytes for 8x8 pixels"), "{err}");
    assert!(err.contains("frame_0000.ppm is not a usable"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

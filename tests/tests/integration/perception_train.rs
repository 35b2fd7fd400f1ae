//! The obstacle detector's training chain end to end: hal-sim renders labelled
//! frames of random worlds, `rover-fw train` learns from them, and the model is
//! scored on frames of other worlds (another seed) that it never saw.

use std::path::{Path, PathBuf};

use hal_sim::{DEFAULT_CELL_PX, DatasetOptions, World, write_dataset};
use rover_fw::app::train::{EvaluateArgs, TrainArgs, run_evaluate, run_train};
use rover_fw::perception::{CellSize, ObstacleModel};

/// A fresh directory for this test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("perception-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn frames(out: &Path, frames: u64, seed: u64) {
    write_dataset(&DatasetOptions {
        out: out.to_owned(),
        frames,
        seed,
        cell_px: DEFAULT_CELL_PX,
        world: World::default(),
    })
    .expect("hal-sim writes the frames");
}

fn train_args(images: &Path, out: &Path) -> TrainArgs {
    TrainArgs {
        images: images.to_owned(),
        out: out.to_owned(),
        seed: 1,
        cell_px: None,
        hidden: 4,
        epochs: 15,
        learning_rate: 0.5,
        decay: 0.0,
        obstacle_weight: 1.0,
        standardise: false,
        absolute_features: false,
        note: Some("hal-sim dataset --frames 30 --seed 1".to_owned()),
        json: false,
    }
}

#[test]
fn a_model_trained_on_hal_sim_frames_beats_calling_every_cell_free_on_other_worlds() {
    let root = temp_dir("held-out");
    let (train_dir, held_dir) = (root.join("train"), root.join("held"));
    frames(&train_dir, 30, 1);
    frames(&held_dir, 20, 1000);
    let model_path = root.join("model.json");
    let report = run_train(&train_args(&train_dir, &model_path)).expect("training runs");
    assert_eq!((report.train_frames, report.validation.frames), (21, 9));

    let model = ObstacleModel::load(&model_path).expect("the written model loads");
    assert_eq!(model.cell, CellSize::square(DEFAULT_CELL_PX as usize));
    let held = run_evaluate(&EvaluateArgs {
        model: Some(model_path),
        images: held_dir,
        json: false,
    })
    .expect("the held-out frames score");
    assert_eq!(held.cells, 20 * 40 * 30);
    assert!(held.obstacle_cells > 0, "{held:?}");
    // Obstacles are a few per cent of the cells: calling all free scores high,
    // so the model must do better than that and find a good share of them.
    assert!(held.accuracy > held.all_free_accuracy, "{held:?}");
    assert!(held.recall > 0.3 && held.precision > 0.3, "{held:?}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn the_builtin_model_scores_above_95_percent_on_worlds_it_was_not_trained_on() {
    // The README's held-out figures are on 150 frames of seed 1000 and 100 of
    // seed 2000; 40 frames of seed 3000 keep this test short.
    let held = temp_dir("builtin");
    frames(&held, 40, 3000);
    let scores = run_evaluate(&EvaluateArgs {
        model: None,
        images: held.clone(),
        json: false,
    })
    .expect("the built-in model scores");
    assert_eq!(ObstacleModel::builtin().cell, CellSize::square(16));
    assert!(scores.accuracy >= 0.95, "{scores:?}");
    assert!(scores.accuracy > scores.all_free_accuracy, "{scores:?}");
    assert!(scores.recall > 0.7 && scores.precision > 0.7, "{scores:?}");
    std::fs::remove_dir_all(&held).unwrap();
}

//! `rover-fw train` and `rover-fw evaluate`: train the obstacle network on a
//! directory of labelled frames and save it as a model file; measure a model on
//! frames it has not seen (thesis 6.1.3).
//!
//! The frames are read by [`crate::perception::frame_set`] (the label format is in
//! the rover-fw README). Training splits by whole frames, 70 % to train and 30 %
//! to validate, shuffled with `--seed`: cells of one frame are alike (the same
//! ground, light and objects), so a split by cell would validate on near copies
//! of training cells and flatter the network.

use std::fmt;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::perception::FeatureMode;
use crate::perception::frame_set::{FrameSet, FrameSetError, LabelledFrame, load_frame_set};
use crate::perception::model::{MAX_NOTE_BYTES, ModelError, ObstacleModel, TrainedOn};
use crate::perception::training::{
    Confusion, Sample, TrainConfig, TrainError, evaluate, split_indices, train_split,
};

/// The flags of `rover-fw train`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Directory of frame_NNNN.ppm files, each with frame_NNNN.json (or a per-cell
    /// frame_NNNN.pgm mask) beside it, as `hal-sim dataset` writes them.
    #[arg(long)]
    pub images: PathBuf,
    /// Where to write the model file (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the frame split, the weights and the sample order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Cell side, pixels (1..=256); the label files must use it. Default: theirs.
    #[arg(long)]
    pub cell_px: Option<usize>,
    /// Hidden perceptrons (1..=256).
    #[arg(long, default_value_t = TrainConfig::default().hidden)]
    pub hidden: usize,
    /// Passes over the training cells (1..=100000).
    #[arg(long, default_value_t = TrainConfig::default().epochs)]
    pub epochs: usize,
    /// Gradient-descent step at the first epoch (0 < rate <= 10).
    #[arg(long, default_value_t = TrainConfig::default().learning_rate)]
    pub learning_rate: f32,
    /// The step shrinks as rate / (1 + decay x epoch) (0..=10).
    #[arg(long, default_value_t = TrainConfig::default().learning_rate_decay)]
    pub decay: f32,
    /// Weight of an obstacle cell's error against a free cell's (0.01..=100).
    #[arg(long, default_value_t = TrainConfig::default().obstacle_weight)]
    pub obstacle_weight: f32,
    /// Feed the network the six features as computed; by default they are taken
    /// relative to each frame's median cell (see the rover-fw README).
    #[arg(long)]
    pub absolute_features: bool,
    /// Train on features standardised over the training cells (folded back into
    /// the network, so the model file takes raw features).
    #[arg(long)]
    pub standardise: bool,
    /// What the frames are, kept in the model file (for example the command that
    /// made them); default: the directory's name.
    #[arg(long)]
    pub note: Option<String>,
    /// Print one JSON line instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// The flags of `rover-fw evaluate`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvaluateArgs {
    /// The model file; default: the model built into the firmware.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Directory of labelled frames, as for `rover-fw train`.
    #[arg(long)]
    pub images: PathBuf,
    /// Print one JSON line instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Why `train` or `evaluate` failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum TrainCommandError {
    /// The frames could not be read.
    Frames(FrameSetError),
    /// Fewer than two frames: one is needed to train and one to validate.
    TooFewFrames(usize),
    /// A flag is out of range.
    Flag(String),
    /// Training refused its input.
    Train(TrainError),
    /// The model file could not be read or written.
    Model(ModelError),
}

impl fmt::Display for TrainCommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Frames(e) => write!(f, "{e}"),
            Self::TooFewFrames(n) => write!(
                f,
                "{n} labelled frame(s): training needs at least 2 (one to validate on)"
            ),
            Self::Flag(why) => write!(f, "{why}"),
            Self::Train(e) => write!(f, "{e}"),
            Self::Model(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for TrainCommandError {}

/// How a model did on a set of frames.
#[derive(Debug, Clone, Serialize)]
pub struct Scores {
    /// Frames scored.
    pub frames: usize,
    /// Cells scored.
    pub cells: usize,
    /// Cells labelled obstacle.
    pub obstacle_cells: usize,
    /// Share of cells classified right.
    pub accuracy: f64,
    /// Share of cells called obstacle that are.
    pub precision: f64,
    /// Share of obstacle cells found.
    pub recall: f64,
    /// What calling every cell free would score: the bar to beat.
    pub all_free_accuracy: f64,
    /// The counts behind the ratios.
    pub confusion: Confusion,
}

impl Scores {
    fn new(frames: usize, confusion: Confusion) -> Self {
        let obstacle_cells = confusion.true_positive + confusion.false_negative;
        let cells = obstacle_cells + confusion.true_negative + confusion.false_positive;
        let free = cells - obstacle_cells;
        Self {
            frames,
            cells,
            obstacle_cells,
            accuracy: confusion.accuracy(),
            precision: confusion.precision(),
            recall: confusion.recall(),
            all_free_accuracy: if cells == 0 {
                0.0
            } else {
                free as f64 / cells as f64
            },
            confusion,
        }
    }

    fn line(&self, what: &str) -> String {
        format!(
            "{what}: {} frames, {} cells ({} obstacle): accuracy {:.4}, precision {:.4}, \
             recall {:.4} (all free would score {:.4})",
            self.frames,
            self.cells,
            self.obstacle_cells,
            self.accuracy,
            self.precision,
            self.recall,
            self.all_free_accuracy
        )
    }
}

/// What a training run made.
#[derive(Debug, Clone, Serialize)]
pub struct TrainReport {
    /// The model file written.
    pub model: PathBuf,
    /// Cell side, pixels.
    pub cell_px: usize,
    /// Hidden perceptrons.
    pub hidden: usize,
    /// Passes over the training cells.
    pub epochs: usize,
    /// The seed.
    pub seed: u64,
    /// Frames trained on.
    pub train_frames: usize,
    /// Cells trained on.
    pub train_cells: usize,
    /// The validation frames' scores.
    pub validation: Scores,
}

/// Trains on the frames the flags name and writes the model.
pub fn run_train(args: &TrainArgs) -> Result<TrainReport, TrainCommandError> {
    let note = match &args.note {
        Some(note) if note.len() > MAX_NOTE_BYTES => {
            return Err(TrainCommandError::Flag(format!(
                "--note is {} bytes, at most {MAX_NOTE_BYTES} are kept",
                note.len()
            )));
        }
        Some(note) => note.clone(),
        None => format!("frames in {}", dir_name(&args.images)),
    };
    let config = TrainConfig {
        hidden: args.hidden,
        epochs: args.epochs,
        seed: args.seed,
        learning_rate: args.learning_rate,
        learning_rate_decay: args.decay,
        obstacle_weight: args.obstacle_weight,
        standardise: args.standardise,
        ..TrainConfig::default()
    };
    config.validate().map_err(TrainCommandError::Train)?;
    if let Some(px) = args.cell_px {
        crate::perception::CellSize::square(px)
            .validate()
            .map_err(|e| TrainCommandError::Flag(format!("--cell-px: {e}")))?;
    }
    let features = if args.absolute_features {
        FeatureMode::Absolute
    } else {
        FeatureMode::FrameRelative
    };
    let mut set = load_frame_set(&args.images, args.cell_px).map_err(TrainCommandError::Frames)?;
    express(&mut set, features);
    if set.frames.len() < 2 {
        return Err(TrainCommandError::TooFewFrames(set.frames.len()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let (validation, training) = split_indices(set.frames.len(), config.validation_share, &mut rng);
    let train_cells = cells_of(&set.frames, &training);
    let validation_cells = cells_of(&set.frames, &validation);
    let outcome =
        train_split(&train_cells, &validation_cells, &config).map_err(TrainCommandError::Train)?;
    let scores = Scores::new(validation.len(), outcome.validation);
    let model = ObstacleModel {
        net: outcome.net,
        cell: set.cell,
        features,
        threshold: config.threshold,
        trained_on: Some(TrainedOn {
            data: note,
            train_frames: training.len(),
            validation_frames: validation.len(),
            train_cells: train_cells.len(),
            validation_cells: validation_cells.len(),
            seed: args.seed,
            epochs: args.epochs,
            accuracy: scores.accuracy,
            precision: scores.precision,
            recall: scores.recall,
        }),
    };
    model.save(&args.out).map_err(TrainCommandError::Model)?;
    Ok(TrainReport {
        model: args.out.clone(),
        cell_px: set.cell.width_px,
        hidden: args.hidden,
        epochs: args.epochs,
        seed: args.seed,
        train_frames: training.len(),
        train_cells: train_cells.len(),
        validation: scores,
    })
}

/// Scores the model the flags name on the frames they name.
pub fn run_evaluate(args: &EvaluateArgs) -> Result<Scores, TrainCommandError> {
    let model = match &args.model {
        Some(path) => ObstacleModel::load(path).map_err(TrainCommandError::Model)?,
        None => ObstacleModel::builtin(),
    };
    if model.cell.width_px != model.cell.height_px {
        return Err(TrainCommandError::Flag(format!(
            "the model's cells are {}x{} px; label files describe square cells only",
            model.cell.width_px, model.cell.height_px
        )));
    }
    let mut set = load_frame_set(&args.images, Some(model.cell.width_px))
        .map_err(TrainCommandError::Frames)?;
    express(&mut set, model.features);
    Ok(score(&model, &set))
}

/// Rewrites every frame's features in `mode`, frame by frame.
fn express(set: &mut FrameSet, mode: FeatureMode) {
    let mut features = Vec::new();
    for frame in &mut set.frames {
        features.clear();
        features.extend(frame.samples.iter().map(|s| s.features));
        mode.apply(&mut features);
        for (sample, f) in frame.samples.iter_mut().zip(&features) {
            sample.features = *f;
        }
    }
}

/// How `model` classifies every cell of `set`, whose features are already
/// expressed in the model's mode.
fn score(model: &ObstacleModel, set: &FrameSet) -> Scores {
    let all: Vec<usize> = (0..set.frames.len()).collect();
    let cells = cells_of(&set.frames, &all);
    Scores::new(
        set.frames.len(),
        evaluate(&model.net, &cells, model.threshold),
    )
}

fn cells_of(frames: &[LabelledFrame], which: &[usize]) -> Vec<Sample> {
    which
        .iter()
        .flat_map(|&i| frames[i].samples.iter().copied())
        .collect()
}

/// The last component of `dir`, never the whole path (a model file may travel).
fn dir_name(dir: &Path) -> String {
    dir.file_name()
        .map_or_else(|| ".".to_owned(), |n| n.to_string_lossy().into_owned())
}

/// `rover-fw train`: trains, writes the model, prints the validation scores (one
/// JSON line with `--json`); one error line on stderr and a failing exit status
/// otherwise.
pub fn main_train(args: &TrainArgs) -> anyhow::Result<ExitCode> {
    match run_train(args) {
        Ok(report) if args.json => println!("{}", serde_json::to_string(&report)?),
        Ok(report) => {
            println!(
                "trained on {} frames ({} cells), split by frame with seed {}",
                report.train_frames, report.train_cells, report.seed
            );
            println!("{}", report.validation.line("validation"));
            println!(
                "wrote {}: {} px cells, {} hidden, {} epochs",
                report.model.display(),
                report.cell_px,
                report.hidden,
                report.epochs
            );
        }
        Err(err) => {
            eprintln!("rover-fw train: {err}");
            return Ok(ExitCode::FAILURE);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `rover-fw evaluate`: prints the model's scores on the frames (one JSON line
/// with `--json`).
pub fn main_evaluate(args: &EvaluateArgs) -> anyhow::Result<ExitCode> {
    match run_evaluate(args) {
        Ok(scores) if args.json => println!("{}", serde_json::to_string(&scores)?),
        Ok(scores) => println!("{}", scores.line("evaluation")),
        Err(err) => {
            eprintln!("rover-fw evaluate: {err}");
            return Ok(ExitCode::FAILURE);
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::training::tests::lab_scene;

    /// A fresh directory of `frames` lab scenes (10x8 cells of 8 px) as
    /// `hal-sim dataset` would write them.
    fn lab_frames(name: &str, frames: u64) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("train-cmd-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for i in 0..frames {
            let (data, labels) = lab_scene(10, 8, 8, 0.7 + 0.05 * i as f32, i);
            let mut ppm = b"P6\n80 64\n255\n".to_vec();
            ppm.extend_from_slice(&data);
            std::fs::write(dir.join(format!("frame_{i:04}.ppm")), ppm).unwrap();
            let labels: Vec<u8> = labels.iter().map(|&l| u8::from(l)).collect();
            let json = format!(
                r#"{{"width":80,"height":64,"cell_px":8,"cols":10,"rows":8,"labels":{labels:?}}}"#
            );
            std::fs::write(dir.join(format!("frame_{i:04}.json")), json).unwrap();
        }
        dir
    }

    fn args(images: &Path, out: &Path) -> TrainArgs {
        TrainArgs {
            images: images.to_owned(),
            out: out.to_owned(),
            seed: 3,
            cell_px: None,
            hidden: 6,
            epochs: 20,
            learning_rate: 0.5,
            decay: 0.0,
            obstacle_weight: 1.0,
            standardise: false,
            absolute_features: false,
            note: None,
            json: false,
        }
    }

    #[test]
    fn training_splits_by_frame_writes_a_model_and_evaluate_reads_it_back() {
        let dir = lab_frames("good", 10);
        let out = dir.join("model.json");
        let report = run_train(&args(&dir, &out)).unwrap();
        // 10 frames of 80 cells: 3 whole frames validate, 7 train.
        assert_eq!((report.train_frames, report.validation.frames), (7, 3));
        assert_eq!((report.train_cells, report.validation.cells), (560, 240));
        assert!(report.validation.accuracy > 0.95, "{report:?}");
        let model = ObstacleModel::load(&out).unwrap();
        assert_eq!(model.cell, crate::perception::CellSize::square(8));
        let note = model.trained_on.as_ref().unwrap();
        assert_eq!(note.data, format!("frames in {}", dir_name(&dir)));
        assert_eq!(note.validation_cells, 240);
        // The same seed makes the same file; evaluation scores every frame.
        let again = dir.join("again.json");
        run_train(&args(&dir, &again)).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
        let scores = run_evaluate(&EvaluateArgs {
            model: Some(out),
            images: dir.clone(),
            json: false,
        })
        .unwrap();
        assert_eq!((scores.frames, scores.cells), (10, 800));
        assert!(scores.accuracy > scores.all_free_accuracy, "{scores:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_directories_flags_and_models_are_refused_with_the_reason() {
        let dir = lab_frames("bad", 1);
        let out = dir.join("model.json");
        let err = run_train(&args(&dir, &out)).unwrap_err().to_string();
        assert!(err.contains("1 labelled frame(s)"), "{err}");
        let cases = [
            (
                TrainArgs {
                    cell_px: Some(0),
                    ..args(&dir, &out)
                },
                "--cell-px: cell size 0x0",
            ),
            (
                TrainArgs {
                    cell_px: Some(16),
                    ..args(&dir, &out)
                },
                "cells of 8 px, but the run uses 16 px",
            ),
            (
                TrainArgs {
                    hidden: 0,
                    ..args(&dir, &out)
                },
                "hidden must be 1..=256",
            ),
            (
                TrainArgs {
                    note: Some("x".repeat(2000)),
                    ..args(&dir, &out)
                },
                "--note is 2000 bytes",
            ),
            (args(&dir.join("empty"), &out), "cannot list frames"),
        ];
        for (a, expected) in cases {
            let err = run_train(&a).unwrap_err().to_string();
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
        }
        assert!(!out.exists(), "no model is written when training fails");
        // The built-in model uses 16 px cells: these 8 px labels do not fit it.
        let err = run_evaluate(&EvaluateArgs {
            model: None,
            images: dir.clone(),
            json: false,
        })
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("cells of 8 px, but the run uses 16 px"),
            "{err}"
        );
        let err = run_evaluate(&EvaluateArgs {
            model: Some(dir.join("frame_0000.json")),
            images: dir.clone(),
            json: false,
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("not a valid model"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! The obstacle model file: a trained network together with the cell size it was
//! trained on and the probability threshold at which a cell counts as an obstacle
//! (thesis 6.1).
//!
//! A network alone says nothing about how the image was cut: run with another cell
//! size it sees other features and gives wrong answers without any error. The model
//! file therefore carries the cell size, and [`ObstacleModel::detector`] builds a
//! detector that cuts frames the same way. The rover ships one model,
//! `rover-fw/models/obstacle.json`, built into the binary ([`ObstacleModel::builtin`]).
//!
//! The file is JSON:
//!
//! ```json
//! {
//!   "format": "rover-fw obstacle model",
//!   "version": 1,
//!   "cell": { "width_px": 16, "height_px": 16 },
//!   "threshold": 0.5,
//!   "trained_on": { "frames": 300, "...": "..." },
//!   "net": { "format": "rover-fw obstacle net", "...": "..." }
//! }
//! ```
//!
//! `trained_on` ([`TrainedOn`]) may be `null`. A model file comes from outside, so
//! loading bounds its size, refuses unknown keys and checks every value.

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::detector::ObstacleDetector;
use super::features::{CellSize, ImageError};
use super::net::{NetError, NetFile, ObstacleNet};

/// Tag written into every model file.
const FORMAT: &str = "rover-fw obstacle model";

/// The model file version this firmware reads and writes.
pub const MODEL_VERSION: u32 = 1;

/// Largest model file read, bytes (a 256-unit network is about 60 kB of JSON).
pub const MAX_MODEL_FILE_BYTES: u64 = 1024 * 1024;

/// Longest free-text field (`trained_on.data`) accepted, bytes.
pub const MAX_NOTE_BYTES: usize = 1024;

/// The shipped model (see the rover-fw README for the commands that make it).
const BUILTIN: &str = include_str!("../../models/obstacle.json");

/// Why a model file could not be read, written or used.
#[derive(Debug)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read or written.
    Io {
        /// The file.
        path: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_MODEL_FILE_BYTES`].
    TooLarge(u64),
    /// The text does not parse as a model file.
    Json(serde_json::Error),
    /// The file parses but is not a model this firmware can use.
    Invalid(String),
    /// The network inside the model is unusable.
    Net(NetError),
    /// The cell size inside the model is unusable.
    Cell(ImageError),
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "obstacle model file {path}: {source}"),
            Self::TooLarge(n) => write!(
                f,
                "obstacle model file is {n} bytes, more than the {MAX_MODEL_FILE_BYTES} allowed"
            ),
            Self::Json(e) => write!(f, "obstacle model file is not a valid model: {e}"),
            Self::Invalid(why) => write!(f, "obstacle model file is unusable: {why}"),
            Self::Net(e) => write!(f, "obstacle model file's net: {e}"),
            Self::Cell(e) => write!(f, "obstacle model file's cell: {e}"),
        }
    }
}

impl std::error::Error for ModelError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Json(e) => Some(e),
            Self::Net(e) => Some(e),
            Self::Cell(e) => Some(e),
            _ => None,
        }
    }
}

/// What a model was trained on and how it did on its validation frames: for the
/// reader of the file, never used by the detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainedOn {
    /// Where the frames came from, in words (for example the command that made them).
    pub data: String,
    /// Frames used for training.
    pub train_frames: usize,
    /// Frames kept back for validation.
    pub validation_frames: usize,
    /// Cells used for training.
    pub train_cells: usize,
    /// Cells kept back for validation.
    pub validation_cells: usize,
    /// Seed of the weights, the split and the sample order.
    pub seed: u64,
    /// Passes over the training cells.
    pub epochs: usize,
    /// Validation accuracy, 0..=1.
    pub accuracy: f64,
    /// Validation precision for obstacles, 0..=1.
    pub precision: f64,
    /// Validation recall for obstacles, 0..=1.
    pub recall: f64,
}

impl TrainedOn {
    /// Checks the text length and that the ratios are within 0..=1.
    fn validate(&self) -> Result<(), ModelError> {
        if self.data.len() > MAX_NOTE_BYTES {
            return Err(ModelError::Invalid(format!(
                "trained_on.data is {} bytes, more than {MAX_NOTE_BYTES}",
                self.data.len()
            )));
        }
        for (key, value) in [
            ("accuracy", self.accuracy),
            ("precision", self.precision),
            ("recall", self.recall),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(ModelError::Invalid(format!(
                    "trained_on.{key} is {value}, expected 0..=1"
                )));
            }
        }
        Ok(())
    }
}

/// A trained obstacle network with the cell size it was trained on.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleModel {
    /// The network.
    pub net: ObstacleNet,
    /// The cell size the network's features were computed on, pixels.
    pub cell: CellSize,
    /// Probability at and above which a cell counts as an obstacle.
    pub threshold: f32,
    /// What the model was trained on, when known.
    pub trained_on: Option<TrainedOn>,
}

/// The JSON form of a model.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    version: u32,
    cell: CellSize,
    threshold: f32,
    trained_on: Option<TrainedOn>,
    net: NetFile,
}

impl ObstacleModel {
    /// The model shipped in `rover-fw/models/obstacle.json`, built into the binary.
    pub fn builtin() -> Self {
        // The shipped file is part of the source; a test parses it, so a broken one
        // never leaves the repository.
        Self::from_json(BUILTIN).expect("the shipped obstacle model parses")
    }

    /// A detector cutting frames into this model's cells.
    pub fn detector(&self) -> Result<ObstacleDetector, ImageError> {
        ObstacleDetector::new(self.net.clone(), self.cell)
    }

    /// The model as JSON.
    pub fn to_json(&self) -> String {
        let file = ModelFile {
            format: FORMAT.to_owned(),
            version: MODEL_VERSION,
            cell: self.cell,
            threshold: self.threshold,
            trained_on: self.trained_on.clone(),
            net: self.net.to_file(),
        };
        // Plain numbers, strings and vectors always serialise.
        let mut text = serde_json::to_string_pretty(&file).expect("a model file always serialises");
        text.push('\n');
        text
    }

    /// A model from JSON, checking the format tag, the version, the cell size, the
    /// threshold and the network. Text over [`MAX_MODEL_FILE_BYTES`] is refused
    /// before it is parsed.
    pub fn from_json(text: &str) -> Result<Self, ModelError> {
        if text.len() as u64 > MAX_MODEL_FILE_BYTES {
            return Err(ModelError::TooLarge(text.len() as u64));
        }
        let file: ModelFile = serde_json::from_str(text).map_err(ModelError::Json)?;
        let invalid = |why: String| Err(ModelError::Invalid(why));
        if file.format != FORMAT {
            return invalid(format!("format is {:?}, expected {FORMAT:?}", file.format));
        }
        if file.version != MODEL_VERSION {
            return invalid(format!(
                "version is {}, this firmware reads version {MODEL_VERSION}",
                file.version
            ));
        }
        let cell = file.cell.validate().map_err(ModelError::Cell)?;
        if !(file.threshold > 0.0 && file.threshold < 1.0) {
            return invalid(format!(
                "threshold is {}, expected strictly between 0 and 1",
                file.threshold
            ));
        }
        if let Some(t) = &file.trained_on {
            t.validate()?;
        }
        Ok(Self {
            net: ObstacleNet::from_file(file.net).map_err(ModelError::Net)?,
            cell,
            threshold: file.threshold,
            trained_on: file.trained_on,
        })
    }

    /// Writes the model as JSON to `path`.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        std::fs::write(path, self.to_json()).map_err(|source| ModelError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Reads a model saved by [`ObstacleModel::save`], refusing files over
    /// [`MAX_MODEL_FILE_BYTES`] without reading them whole.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        use std::io::Read as _;
        let io = |source| ModelError::Io {
            path: path.display().to_string(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        // Read one byte past the limit: the size on disk may change while reading.
        let mut bytes = Vec::new();
        file.take(MAX_MODEL_FILE_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        if bytes.len() as u64 > MAX_MODEL_FILE_BYTES {
            return Err(ModelError::TooLarge(bytes.len() as u64));
        }
        let text = String::from_utf8(bytes)
            .map_err(|_| ModelError::Invalid(format!("{} is not UTF-8 text", path.display())))?;
        Self::from_json(&text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> ObstacleModel {
        ObstacleModel {
            net: ObstacleNet::new(3, 5).unwrap(),
            cell: CellSize::square(16),
            threshold: 0.5,
            trained_on: Some(TrainedOn {
                data: "hal-sim dataset --frames 10 --seed 1".to_owned(),
                train_frames: 7,
                validation_frames: 3,
                train_cells: 8400,
                validation_cells: 3600,
                seed: 1,
                epochs: 20,
                accuracy: 0.97,
                precision: 0.9,
                recall: 0.8,
            }),
        }
    }

    #[test]
    fn a_saved_model_loads_back_identical_with_its_cell_size() {
        let m = model();
        assert_eq!(ObstacleModel::from_json(&m.to_json()).unwrap(), m);
        let dir = std::env::temp_dir().join(format!("obstacle-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("model.json");
        m.save(&path).unwrap();
        let back = ObstacleModel::load(&path).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.detector().unwrap().cell(), CellSize::square(16));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_builtin_model_parses_and_cuts_frames_in_16_pixel_cells() {
        // The rover-fw README says the shipped model uses 16 px cells.
        let m = ObstacleModel::builtin();
        assert_eq!(m.cell, CellSize::square(16));
        assert!(m.threshold > 0.0 && m.threshold < 1.0);
        let t = m
            .trained_on
            .as_ref()
            .expect("the shipped model says what it saw");
        assert!(t.train_frames > 0 && t.validation_frames > 0, "{t:?}");
    }

    #[test]
    fn broken_and_hostile_model_files_are_refused_with_the_reason() {
        let good: serde_json::Value = serde_json::from_str(&model().to_json()).unwrap();
        let with = |path: &[&str], value: serde_json::Value| {
            let mut v = good.clone();
            let mut at = &mut v;
            for key in &path[..path.len() - 1] {
                at = &mut at[*key];
            }
            at[path[path.len() - 1]] = value;
            v.to_string()
        };
        let deep = "[".repeat(100_000);
        let cases = [
            (String::new(), "not a valid model"),
            ("{".to_owned(), "not a valid model"),
            ("[1, 2]".to_owned(), "not a valid model"),
            (deep, "not a valid model"),
            (with(&["format"], "x".into()), "format is \"x\""),
            (with(&["version"], 2.into()), "version is 2"),
            (with(&["version"], (-1).into()), "not a valid model"),
            (with(&["cell", "width_px"], 0.into()), "cell size 0x16"),
            (with(&["cell", "height_px"], 100_000.into()), "16x100000"),
            (
                with(&["cell", "width_px"], 1e30.into()),
                "not a valid model",
            ),
            (with(&["threshold"], 1.0.into()), "threshold is 1"),
            (with(&["threshold"], 0.0.into()), "threshold is 0"),
            (with(&["threshold"], serde_json::Value::Null), "not a valid"),
            (with(&["extra"], 1.into()), "unknown field"),
            (with(&["net", "hidden"], 4.into()), "do not match"),
            (
                with(&["net", "hidden"], 1_000_000.into()),
                "outside 1..=256",
            ),
            (with(&["net", "output_bias"], 1e300.into()), "out of range"),
            (with(&["trained_on", "recall"], 2.0.into()), "recall is 2"),
            (
                with(&["trained_on", "data"], "x".repeat(5000).into()),
                "5000 bytes",
            ),
        ];
        for (text, expected) in cases {
            let err = ObstacleModel::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
        }
        let no_note = with(&["trained_on"], serde_json::Value::Null);
        assert_eq!(ObstacleModel::from_json(&no_note).unwrap().trained_on, None);
        let huge = " ".repeat(MAX_MODEL_FILE_BYTES as usize + 1);
        assert!(matches!(
            ObstacleModel::from_json(&huge),
            Err(ModelError::TooLarge(_))
        ));
    }

    #[test]
    fn unreadable_oversized_and_binary_files_are_refused_naming_the_file() {
        let dir = std::env::temp_dir().join(format!("obstacle-model-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.json");
        let err = ObstacleModel::load(&missing).unwrap_err().to_string();
        assert!(err.contains("missing.json"), "{err}");
        let big = dir.join("big.json");
        std::fs::write(&big, vec![b' '; MAX_MODEL_FILE_BYTES as usize + 10]).unwrap();
        assert!(matches!(
            ObstacleModel::load(&big),
            Err(ModelError::TooLarge(_))
        ));
        let binary = dir.join("binary.json");
        std::fs::write(&binary, [0xff, 0xfe, 0x00]).unwrap();
        let err = ObstacleModel::load(&binary).unwrap_err().to_string();
        assert!(err.contains("binary.json is not UTF-8"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! Training the obstacle network from labelled cells (thesis 6.1.2-6.1.3, Figure 6.4).
//!
//! The user labels cells of sample images as obstacle or not; the labelled cells are
//! shuffled with a seed, 70 % train the network by back-propagation and the other
//! 30 % validate it (thesis 6.1.3). The result reports accuracy, precision and
//! recall on the validation cells.

use std::fmt;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::features::{
    CellFeatures, CellSize, FEATURE_COUNT, ImageError, RgbImage, extract_features,
};
use super::net::{NetError, ObstacleNet};

/// Most samples one training run accepts.
pub const MAX_SAMPLES: usize = 2_000_000;

/// One labelled cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The cell's six colour features.
    pub features: CellFeatures,
    /// Whether the user marked the cell as an obstacle.
    pub obstacle: bool,
}

/// How a network is trained.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Hidden perceptrons.
    pub hidden: usize,
    /// Passes over the training share.
    pub epochs: usize,
    /// Gradient-descent step.
    pub learning_rate: f32,
    /// Seed of the weights, the split and the sample order.
    pub seed: u64,
    /// Share of the samples kept back for validation (thesis: 0.3).
    pub validation_share: f64,
    /// Probability at and above which a cell counts as an obstacle.
    pub threshold: f32,
    /// Train on features standardised to zero mean and unit spread over the
    /// training cells (folded back into the first layer afterwards).
    pub standardise: bool,
    /// The step shrinks as `learning_rate / (1 + decay * epoch)`.
    pub learning_rate_decay: f32,
    /// Weight of an obstacle cell's error against a free cell's (obstacles are
    /// few; above 1 trades precision for recall).
    pub obstacle_weight: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            hidden: 8,
            epochs: 60,
            learning_rate: 0.5,
            seed: 1,
            validation_share: 0.3,
            threshold: 0.5,
            // Measured on hal-sim frames: standardising trained as well on the
            // validation frames but scored worse on other worlds (rover-fw README).
            standardise: false,
            learning_rate_decay: 0.0,
            obstacle_weight: 1.0,
        }
    }
}

/// Why training could not run.
#[derive(Debug)]
#[non_exhaustive]
pub enum TrainError {
    /// Too few samples to leave at least one for training and one for validation,
    /// or more than [`MAX_SAMPLES`].
    SampleCount(usize),
    /// A configuration value is outside its range.
    Config {
        /// The setting.
        key: &'static str,
        /// Its range.
        range: &'static str,
    },
    /// The network could not be made.
    Net(NetError),
    /// A sample image could not be split into cells.
    Image(ImageError),
    /// The labels do not match the image's cells.
    LabelCount {
        /// Cells in the image.
        cells: usize,
        /// Labels given.
        labels: usize,
    },
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SampleCount(n) => write!(
                f,
                "{n} labelled cells: training needs at least 2 and at most {MAX_SAMPLES}"
            ),
            Self::Config { key, range } => write!(f, "training setting {key} must be {range}"),
            Self::Net(e) => write!(f, "{e}"),
            Self::Image(e) => write!(f, "{e}"),
            Self::LabelCount { cells, labels } => write!(
                f,
                "{labels} labels given for an image of {cells} cells (one per cell, row-major)"
            ),
        }
    }
}

impl std::error::Error for TrainError {}

/// Counts of the validation cells by truth and prediction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Confusion {
    /// Obstacles predicted as obstacles.
    pub true_positive: usize,
    /// Free cells predicted as obstacles.
    pub false_positive: usize,
    /// Free cells predicted as free.
    pub true_negative: usize,
    /// Obstacles predicted as free.
    pub false_negative: usize,
}

impl Confusion {
    /// Counts one prediction.
    pub fn add(&mut self, truth: bool, predicted: bool) {
        match (truth, predicted) {
            (true, true) => self.true_positive += 1,
            (false, true) => self.false_positive += 1,
            (false, false) => self.true_negative += 1,
            (true, false) => self.false_negative += 1,
        }
    }

    /// Share of cells classified right (0 when there are none).
    pub fn accuracy(&self) -> f64 {
        ratio(
            self.true_positive + self.true_negative,
            self.true_positive + self.true_negative + self.false_positive + self.false_negative,
        )
    }

    /// Share of predicted obstacles that are obstacles (0 when none was predicted).
    pub fn precision(&self) -> f64 {
        ratio(self.true_positive, self.true_positive + self.false_positive)
    }

    /// Share of obstacles that were found (0 when there are none).
    pub fn recall(&self) -> f64 {
        ratio(self.true_positive, self.true_positive + self.false_negative)
    }
}

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// A trained network and how it did on the validation share.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The trained network.
    pub net: ObstacleNet,
    /// Validation counts.
    pub validation: Confusion,
    /// Validation accuracy.
    pub accuracy: f64,
    /// Validation precision.
    pub precision: f64,
    /// Validation recall.
    pub recall: f64,
    /// Samples used for training.
    pub train_count: usize,
    /// Samples used for validation.
    pub validation_count: usize,
}

impl TrainConfig {
    /// Checks every value against its range (one row per key).
    pub fn validate(&self) -> Result<(), TrainError> {
        let checks: [(&'static str, bool, &'static str); 7] = [
            ("hidden", (1..=256).contains(&self.hidden), "1..=256"),
            ("epochs", (1..=100_000).contains(&self.epochs), "1..=100000"),
            (
                "learning_rate",
                self.learning_rate.is_finite()
                    && self.learning_rate > 0.0
                    && self.learning_rate <= 10.0,
                "in (0, 10]",
            ),
            (
                "validation_share",
                self.validation_share > 0.0 && self.validation_share < 1.0,
                "in (0, 1)",
            ),
            (
                "threshold",
                self.threshold > 0.0 && self.threshold < 1.0,
                "in (0, 1)",
            ),
            (
                "learning_rate_decay",
                (0.0..=10.0).contains(&self.learning_rate_decay),
                "in [0, 10]",
            ),
            (
                "obstacle_weight",
                (0.01..=100.0).contains(&self.obstacle_weight),
                "in [0.01, 100]",
            ),
        ];
        match checks.into_iter().find(|(_, ok, _)| !ok) {
            Some((key, _, range)) => Err(TrainError::Config { key, range }),
            None => Ok(()),
        }
    }
}

/// Splits `0..n` into a validation share and the rest, shuffled with `rng`: at
/// least one index on each side (`n` must be 2 or more).
pub fn split_indices(n: usize, share: f64, rng: &mut ChaCha8Rng) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(rng);
    let validation_count = ((n as f64 * share).round() as usize).clamp(1, n.max(2) - 1);
    let training = order.split_off(validation_count.min(n));
    (order, training)
}

/// Trains a network on a seeded 70/30 split of `samples` by cell (thesis 6.1.3)
/// and returns it with its validation accuracy, precision and recall.
pub fn train(samples: &[Sample], config: &TrainConfig) -> Result<TrainOutcome, TrainError> {
    config.validate()?;
    let n = samples.len();
    if !(2..=MAX_SAMPLES).contains(&n) {
        return Err(TrainError::SampleCount(n));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let (validation, training) = split_indices(n, config.validation_share, &mut rng);
    let pick = |idx: &[usize]| idx.iter().map(|&i| samples[i]).collect::<Vec<_>>();
    train_split(&pick(&training), &pick(&validation), config)
}

/// Trains a network on `training` by back-propagation (thesis Figure 6.3) and
/// measures it on `validation`: the caller chose the split, for example by whole
/// frames so that no validation cell has a neighbour among the training cells.
pub fn train_split(
    training: &[Sample],
    validation: &[Sample],
    config: &TrainConfig,
) -> Result<TrainOutcome, TrainError> {
    config.validate()?;
    let total = training.len().saturating_add(validation.len());
    if training.is_empty() || validation.is_empty() || total > MAX_SAMPLES {
        return Err(TrainError::SampleCount(total));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed);
    let (mean, scale) = if config.standardise {
        standardisation(training)
    } else {
        ([0.0; FEATURE_COUNT], [1.0; FEATURE_COUNT])
    };
    let inputs: Vec<CellFeatures> = training
        .iter()
        .map(|s| std::array::from_fn(|c| (s.features[c] - mean[c]) / scale[c]))
        .collect();
    let mut order: Vec<usize> = (0..training.len()).collect();
    let mut net = ObstacleNet::new(config.hidden, config.seed).map_err(TrainError::Net)?;
    for epoch in 0..config.epochs {
        order.shuffle(&mut rng);
        let rate = config.learning_rate / (1.0 + config.learning_rate_decay * epoch as f32);
        for &i in &order {
            let obstacle = training[i].obstacle;
            // Weighting a sample's squared error scales its gradient step.
            let weight = if obstacle {
                config.obstacle_weight
            } else {
                1.0
            };
            net.train_sample(&inputs[i], f32::from(u8::from(obstacle)), rate * weight);
        }
    }
    net.absorb_standardisation(&mean, &scale)
        .map_err(TrainError::Net)?;
    let confusion = evaluate(&net, validation, config.threshold);
    Ok(TrainOutcome {
        net,
        validation: confusion,
        accuracy: confusion.accuracy(),
        precision: confusion.precision(),
        recall: confusion.recall(),
        train_count: training.len(),
        validation_count: validation.len(),
    })
}

/// Mean and standard deviation of each feature over `samples` (a spread below
/// 1e-3 counts as 1e-3, so a constant feature cannot divide by zero).
fn standardisation(samples: &[Sample]) -> (CellFeatures, CellFeatures) {
    let n = samples.len().max(1) as f64;
    let mut sum = [0.0f64; FEATURE_COUNT];
    let mut squares = [0.0f64; FEATURE_COUNT];
    for s in samples {
        for c in 0..FEATURE_COUNT {
            let v = f64::from(s.features[c]);
            sum[c] += v;
            squares[c] += v * v;
        }
    }
    let mean: CellFeatures = std::array::from_fn(|c| (sum[c] / n) as f32);
    let scale: CellFeatures = std::array::from_fn(|c| {
        let m = sum[c] / n;
        ((squares[c] / n - m * m).max(0.0).sqrt() as f32).max(1e-3)
    });
    (mean, scale)
}

/// Counts how `net` classifies `samples` at `threshold`.
pub fn evaluate(net: &ObstacleNet, samples: &[Sample], threshold: f32) -> Confusion {
    let mut confusion = Confusion::default();
    let mut probabilities = Vec::new();
    for chunk in samples.chunks(4096) {
        let features: Vec<CellFeatures> = chunk.iter().map(|s| s.features).collect();
        net.forward_batch(&features, &mut probabilities);
        for (s, p) in chunk.iter().zip(&probabilities) {
            confusion.add(s.obstacle, *p >= threshold);
        }
    }
    confusion
}

/// The labelled cells of one image: `labels` holds one flag per whole cell,
/// row-major from the top-left (the user's marking of Figure 6.4).
pub fn samples_from_image(
    image: &RgbImage<'_>,
    cell: CellSize,
    labels: &[bool],
) -> Result<Vec<Sample>, TrainError> {
    let grid = extract_features(image, cell).map_err(TrainError::Image)?;
    if labels.len() != grid.features.len() {
        return Err(TrainError::LabelCount {
            cells: grid.features.len(),
            labels: labels.len(),
        });
    }
    Ok(grid
        .features
        .iter()
        .zip(labels)
        .map(|(&features, &obstacle)| Sample { features, obstacle })
        .collect())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::Rng;

    /// A floor of grey-brown noise with red "cups" in some cells, under a lighting
    /// factor: the thesis's engineered lab scene. Returns the RGB8 buffer and the
    /// cell labels.
    pub(crate) fn lab_scene(
        cols: usize,
        rows: usize,
        cell: usize,
        light: f32,
        seed: u64,
    ) -> (Vec<u8>, Vec<bool>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let labels: Vec<bool> = (0..cols * rows).map(|_| rng.random_bool(0.3)).collect();
        let (w, h) = (cols * cell, rows * cell);
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let cup = labels[(y / cell) * cols + x / cell];
                let base = if cup {
                    [200.0, 40.0, 35.0]
                } else {
                    [120.0, 105.0, 90.0]
                };
                let noise = if cup { 25.0 } else { 20.0 };
                for c in 0..3 {
                    let v = (base[c] + rng.random_range(-noise..noise)) * light;
                    data[(y * w + x) * 3 + c] = v.clamp(0.0, 255.0) as u8;
                }
            }
        }
        (data, labels)
    }

    fn lab_samples(images: u64) -> Vec<Sample> {
        let mut samples = Vec::new();
        for i in 0..images {
            let light = 0.6 + 0.1 * i as f32;
            let (data, labels) = lab_scene(10, 8, 8, light, i);
            let image = RgbImage::new(80, 64, &data).unwrap();
            samples.extend(samples_from_image(&image, CellSize::square(8), &labels).unwrap());
        }
        samples
    }

    #[test]
    fn a_network_trained_on_lab_scenes_finds_the_red_cups_in_the_validation_share() {
        let samples = lab_samples(6);
        let outcome = train(&samples, &TrainConfig::default()).unwrap();
        assert_eq!(
            outcome.train_count + outcome.validation_count,
            samples.len()
        );
        assert_eq!(
            outcome.validation_count,
            (samples.len() as f64 * 0.3).round() as usize
        );
        assert!(outcome.accuracy > 0.95, "{outcome:?}");
        assert!(
            outcome.precision > 0.9 && outcome.recall > 0.9,
            "{outcome:?}"
        );
    }

    #[test]
    fn a_network_trained_on_standardised_features_takes_raw_ones_afterwards() {
        let samples = lab_samples(6);
        let config = TrainConfig {
            standardise: true,
            learning_rate: 0.1,
            learning_rate_decay: 0.05,
            ..TrainConfig::default()
        };
        let outcome = train(&samples, &config).unwrap();
        // The validation cells go through `forward` raw: this only scores well
        // when the standardisation was folded into the first layer.
        assert!(outcome.accuracy > 0.95, "{outcome:?}");
        let plain = train(&samples, &TrainConfig::default()).unwrap();
        assert_ne!(outcome.net, plain.net);
    }

    #[test]
    fn training_with_the_same_seed_is_reproducible_and_another_seed_differs() {
        let samples = lab_samples(2);
        let config = TrainConfig {
            epochs: 5,
            ..TrainConfig::default()
        };
        let a = train(&samples, &config).unwrap();
        let b = train(&samples, &config).unwrap();
        assert_eq!(a.net, b.net);
        assert_eq!(a.validation, b.validation);
        let c = train(&samples, &TrainConfig { seed: 2, ..config }).unwrap();
        assert_ne!(a.net, c.net);
    }

    #[test]
    fn the_metrics_follow_their_definitions() {
        let mut m = Confusion::default();
        for (truth, predicted, times) in [
            (true, true, 6),
            (false, true, 2),
            (false, false, 10),
            (true, false, 2),
        ] {
            for _ in 0..times {
                m.add(truth, predicted);
            }
        }
        assert!((m.accuracy() - 0.8).abs() < 1e-12);
        assert!((m.precision() - 0.75).abs() < 1e-12);
        assert!((m.recall() - 0.75).abs() < 1e-12);
        assert_eq!(Confusion::default().precision(), 0.0);
    }

    #[test]
    fn bad_training_input_is_refused_with_the_setting_or_count_named() {
        let one = lab_samples(1)[..1].to_vec();
        let err = train(&one, &TrainConfig::default()).unwrap_err();
        assert!(err.to_string().contains("1 labelled cells"), "{err}");
        let samples = lab_samples(1);
        for (config, key) in [
            (
                TrainConfig {
                    hidden: 0,
                    ..TrainConfig::default()
                },
                "hidden",
            ),
            (
                TrainConfig {
                    epochs: 0,
                    ..TrainConfig::default()
                },
                "epochs",
            ),
            (
                TrainConfig {
                    learning_rate: f32::NAN,
                    ..TrainConfig::default()
                },
                "learning_rate",
            ),
            (
                TrainConfig {
                    validation_share: 1.0,
                    ..TrainConfig::default()
                },
                "validation_share",
            ),
            (
                TrainConfig {
                    threshold: 0.0,
                    ..TrainConfig::default()
                },
                "threshold",
            ),
            (
                TrainConfig {
                    learning_rate_decay: -1.0,
                    ..TrainConfig::default()
                },
                "learning_rate_decay",
            ),
            (
                TrainConfig {
                    obstacle_weight: f32::INFINITY,
                    ..TrainConfig::default()
                },
                "obstacle_weight",
            ),
        ] {
            let err = train(&samples, &config).unwrap_err().to_string();
            assert!(err.contains(key), "{key} not in {err}");
        }
        let (data, _) = lab_scene(2, 2, 4, 1.0, 0);
        let image = RgbImage::new(8, 8, &data).unwrap();
        let err = samples_from_image(&image, CellSize::square(4), &[true]).unwrap_err();
        assert!(
            err.to_string()
                .contains("1 labels given for an image of 4 cells"),
            "{err}"
        );
    }
}

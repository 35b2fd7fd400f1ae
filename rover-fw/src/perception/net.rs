//! The three-layer obstacle network (thesis 6.1.1, Figures 6.1-6.3).
//!
//! Six colour features in, one hidden layer of sigmoid perceptrons, one sigmoid
//! output: the probability that the cell is an obstacle. Training is the classical
//! back-propagation of Figure 6.3 (gradient descent on the squared error, one
//! sample at a time). Weights start from a seeded generator so a training run is
//! reproducible. The network goes to and from JSON inside a model file
//! ([`super::model`]); reading checks every dimension and value, since a model
//! file comes from outside.

use std::fmt;

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::features::{CellFeatures, FEATURE_COUNT};

/// Largest hidden layer accepted (a network file is outside input).
pub const MAX_HIDDEN: usize = 256;

/// Tag written into every network file.
const FORMAT: &str = "rover-fw obstacle net";

/// Why a network could not be made, read or written.
#[derive(Debug)]
#[non_exhaustive]
pub enum NetError {
    /// The hidden layer size is zero or above [`MAX_HIDDEN`].
    HiddenSize(usize),
    /// The JSON does not parse as a network file.
    Json(serde_json::Error),
    /// The JSON parses but the network in it is not usable.
    Invalid(String),
}

impl fmt::Display for NetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::HiddenSize(n) => {
                write!(f, "hidden layer size {n} is outside 1..={MAX_HIDDEN}")
            }
            Self::Json(e) => write!(f, "obstacle net file is not valid JSON: {e}"),
            Self::Invalid(why) => write!(f, "obstacle net file is unusable: {why}"),
        }
    }
}

impl std::error::Error for NetError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Json(e) => Some(e),
            _ => None,
        }
    }
}

/// The network: `hidden x 6` input weights, `hidden` biases, `hidden` output
/// weights and one output bias.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleNet {
    input_weights: DMatrix<f32>,
    hidden_bias: DVector<f32>,
    output_weights: DVector<f32>,
    output_bias: f32,
}

/// The JSON form of a network (also embedded in a model file).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct NetFile {
    format: String,
    inputs: usize,
    hidden: usize,
    /// One row of `inputs` weights per hidden perceptron.
    input_weights: Vec<Vec<f32>>,
    hidden_bias: Vec<f32>,
    output_weights: Vec<f32>,
    output_bias: f32,
}

/// The logistic activation of every perceptron (Figure 6.1).
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl ObstacleNet {
    /// A network with `hidden` perceptrons and small random weights drawn from a
    /// generator seeded with `seed` (same seed, same network).
    pub fn new(hidden: usize, seed: u64) -> Result<Self, NetError> {
        if !(1..=MAX_HIDDEN).contains(&hidden) {
            return Err(NetError::HiddenSize(hidden));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Uniform in +-1/sqrt(fan-in): the sigmoids start in their linear range.
        let mut draw = |fan_in: usize| {
            let bound = 1.0 / (fan_in as f32).sqrt();
            rng.random_range(-bound..bound)
        };
        let input_weights = DMatrix::from_fn(hidden, FEATURE_COUNT, |_, _| draw(FEATURE_COUNT));
        let hidden_bias = DVector::from_fn(hidden, |_, _| draw(FEATURE_COUNT));
        let output_weights = DVector::from_fn(hidden, |_, _| draw(hidden));
        let output_bias = draw(hidden);
        Ok(Self {
            input_weights,
            hidden_bias,
            output_weights,
            output_bias,
        })
    }

    /// Number of hidden perceptrons.
    pub fn hidden(&self) -> usize {
        self.hidden_bias.len()
    }

    /// Obstacle probability of one cell (forward pass of Figure 6.2).
    pub fn forward(&self, features: &CellFeatures) -> f32 {
        let x = DVector::from_column_slice(features);
        let hidden = (&self.input_weights * x + &self.hidden_bias).map(sigmoid);
        sigmoid(self.output_weights.dot(&hidden) + self.output_bias)
    }

    /// Obstacle probabilities of many cells at once, into `out` (cleared first):
    /// one matrix product per layer, which is what keeps a frame cheap.
    pub fn forward_batch(&self, features: &[CellFeatures], out: &mut Vec<f32>) {
        out.clear();
        if features.is_empty() {
            return;
        }
        // `[f32; 6]` rows laid end to end are exactly a column-major 6 x n matrix.
        let flat = features.as_flattened();
        let x = DMatrix::from_column_slice(FEATURE_COUNT, features.len(), flat);
        let mut hidden = &self.input_weights * x;
        for mut column in hidden.column_iter_mut() {
            column += &self.hidden_bias;
            column.apply(|v| *v = sigmoid(*v));
        }
        let output = self.output_weights.transpose() * hidden;
        out.extend(output.iter().map(|v| sigmoid(v + self.output_bias)));
    }

    /// Folds an input standardisation into the first layer: a network trained on
    /// features `(x - mean) / scale` becomes one that takes the raw features `x`
    /// and gives the same outputs, so a model file never needs the statistics.
    /// Every `scale` must be positive and finite.
    pub fn absorb_standardisation(
        &mut self,
        mean: &CellFeatures,
        scale: &CellFeatures,
    ) -> Result<(), NetError> {
        if let Some(bad) = scale.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(NetError::Invalid(format!(
                "feature scale {bad} is not positive and finite"
            )));
        }
        // W (x - m) / s + b = (W / s) x + (b - (W / s) m), one column per feature.
        for (c, (m, s)) in mean.iter().zip(scale).enumerate() {
            let mut column = self.input_weights.column_mut(c);
            column /= *s;
            self.hidden_bias -= &column * *m;
        }
        Ok(())
    }

    /// One back-propagation step on one sample (Figure 6.3): forward pass, output
    /// and hidden deltas of the squared error, gradient-descent update with
    /// `learning_rate`. Returns the squared error before the update.
    pub fn train_sample(
        &mut self,
        features: &CellFeatures,
        target: f32,
        learning_rate: f32,
    ) -> f32 {
        let x = DVector::from_column_slice(features);
        let hidden = (&self.input_weights * &x + &self.hidden_bias).map(sigmoid);
        let output = sigmoid(self.output_weights.dot(&hidden) + self.output_bias);
        let error = target - output;
        // Deltas use the sigmoid's derivative s(1 - s).
        let delta_out = error * output * (1.0 - output);
        let delta_hidden = self
            .output_weights
            .component_mul(&hidden.map(|h| h * (1.0 - h)))
            * delta_out;
        self.output_weights += &hidden * (learning_rate * delta_out);
        self.output_bias += learning_rate * delta_out;
        self.input_weights += &delta_hidden * x.transpose() * learning_rate;
        self.hidden_bias += &delta_hidden * learning_rate;
        error * error
    }

    /// The network's JSON form, as a value to serialise.
    pub(crate) fn to_file(&self) -> NetFile {
        NetFile {
            format: FORMAT.to_owned(),
            inputs: FEATURE_COUNT,
            hidden: self.hidden(),
            input_weights: self
                .input_weights
                .row_iter()
                .map(|r| r.iter().copied().collect())
                .collect(),
            hidden_bias: self.hidden_bias.iter().copied().collect(),
            output_weights: self.output_weights.iter().copied().collect(),
            output_bias: self.output_bias,
        }
    }

    /// The network as JSON.
    pub fn to_json(&self) -> String {
        // Plain vectors and numbers always serialise.
        serde_json::to_string_pretty(&self.to_file()).expect("a net file always serialises")
    }

    /// A network from JSON, checking the format tag, every dimension and that every
    /// weight is finite.
    pub fn from_json(text: &str) -> Result<Self, NetError> {
        let file: NetFile = serde_json::from_str(text).map_err(NetError::Json)?;
        Self::from_file(file)
    }

    /// A network from its parsed JSON form, checking the format tag, every
    /// dimension and that every weight is finite.
    pub(crate) fn from_file(file: NetFile) -> Result<Self, NetError> {
        let invalid = |why: String| Err(NetError::Invalid(why));
        if file.format != FORMAT {
            return invalid(format!("format is {:?}, expected {FORMAT:?}", file.format));
        }
        if file.inputs != FEATURE_COUNT {
            return invalid(format!(
                "inputs is {}, expected {FEATURE_COUNT}",
                file.inputs
            ));
        }
        let hidden = file.hidden;
        if !(1..=MAX_HIDDEN).contains(&hidden) {
            return Err(NetError::HiddenSize(hidden));
        }
        let rows_ok = file.input_weights.len() == hidden
            && file.input_weights.iter().all(|r| r.len() == FEATURE_COUNT);
        if !rows_ok || file.hidden_bias.len() != hidden || file.output_weights.len() != hidden {
            return invalid(format!(
                "weight arrays do not match hidden = {hidden} and inputs = {FEATURE_COUNT}"
            ));
        }
        let all = file
            .input_weights
            .iter()
            .flatten()
            .chain(&file.hidden_bias)
            .chain(&file.output_weights)
            .chain(std::iter::once(&file.output_bias));
        if let Some(bad) = all.into_iter().find(|v| !v.is_finite()) {
            return invalid(format!("weight {bad} is not finite"));
        }
        Ok(Self {
            input_weights: DMatrix::from_fn(hidden, FEATURE_COUNT, |r, c| file.input_weights[r][c]),
            hidden_bias: DVector::from_vec(file.hidden_bias),
            output_weights: DVector::from_vec(file.output_weights),
            output_bias: file.output_bias,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_network_and_another_seed_another() {
        let a = ObstacleNet::new(5, 7).unwrap();
        assert_eq!(a, ObstacleNet::new(5, 7).unwrap());
        assert_ne!(a, ObstacleNet::new(5, 8).unwrap());
        assert!(matches!(
            ObstacleNet::new(0, 1),
            Err(NetError::HiddenSize(0))
        ));
    }

    #[test]
    fn the_batch_forward_pass_equals_the_single_cell_one() {
        let net = ObstacleNet::new(7, 3).unwrap();
        let cells = [
            [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            [0.9, 0.0, 0.1, 0.05, 0.1, 0.02],
        ];
        let mut out = Vec::new();
        net.forward_batch(&cells, &mut out);
        for (cell, p) in cells.iter().zip(&out) {
            assert!((net.forward(cell) - p).abs() < 1e-6);
        }
    }

    #[test]
    fn an_absorbed_standardisation_gives_raw_features_the_trained_outputs() {
        let trained = ObstacleNet::new(5, 4).unwrap();
        let mean = [0.5, 0.1, 0.4, 0.08, 0.3, 0.05];
        let scale = [0.2, 0.05, 0.25, 0.04, 0.1, 0.02];
        let mut folded = trained.clone();
        folded.absorb_standardisation(&mean, &scale).unwrap();
        for raw in [[0.6, 0.12, 0.2, 0.0, 0.9, 0.3], [0.0; 6]] {
            let mut standard = raw;
            for c in 0..FEATURE_COUNT {
                standard[c] = (raw[c] - mean[c]) / scale[c];
            }
            let (want, got) = (trained.forward(&standard), folded.forward(&raw));
            assert!((want - got).abs() < 1e-5, "{want} vs {got}");
        }
        let err = folded.absorb_standardisation(&mean, &[0.0; 6]).unwrap_err();
        assert!(err.to_string().contains("scale 0 is not positive"), "{err}");
    }

    #[test]
    fn back_propagation_lowers_the_error_on_a_sample() {
        let mut net = ObstacleNet::new(4, 11).unwrap();
        let x = [0.8, 0.1, 0.2, 0.1, 0.1, 0.1];
        let first = net.train_sample(&x, 1.0, 0.5);
        for _ in 0..200 {
            net.train_sample(&x, 1.0, 0.5);
        }
        let last = net.train_sample(&x, 1.0, 0.5);
        assert!(last < first / 4.0, "{first} -> {last}");
        assert!(net.forward(&x) > 0.9);
    }

    #[test]
    fn a_saved_network_loads_back_identical() {
        let net = ObstacleNet::new(6, 99).unwrap();
        let back = ObstacleNet::from_json(&net.to_json()).unwrap();
        assert_eq!(net, back);
    }

    #[test]
    fn malformed_network_files_are_refused_with_the_reason() {
        let good: serde_json::Value =
            serde_json::from_str(&ObstacleNet::new(2, 1).unwrap().to_json()).unwrap();
        let with = |key: &str, value: serde_json::Value| {
            let mut v = good.clone();
            v[key] = value;
            v.to_string()
        };
        let cases = [
            ("{".to_owned(), "not valid JSON"),
            (with("format", "other".into()), "format is"),
            (with("inputs", 5.into()), "inputs is 5"),
            (with("hidden", 3.into()), "do not match"),
            (with("hidden", 100000.into()), "outside 1..=256"),
            (
                with("hidden_bias", serde_json::json!([1.0])),
                "do not match",
            ),
            (
                with("input_weights", serde_json::json!([[1, 2], [3, 4]])),
                "do not match",
            ),
            (with("output_bias", "x".into()), "not valid JSON"),
            (with("extra", 1.into()), "unknown field"),
        ];
        for (text, expected) in cases {
            let err = ObstacleNet::from_json(&text).unwrap_err().to_string();
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
        }
        // JSON has no infinity, but a huge literal overflows f32 to it.
        let text = with("output_bias", serde_json::json!(1e300));
        let err = ObstacleNet::from_json(&text);
        assert!(err.is_err(), "an infinite weight must be refused");
    }
}

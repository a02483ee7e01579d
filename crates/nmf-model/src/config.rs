//! Architecture and training recipe, both plain data (serde) so a checkpoint's
//! description fully determines its networks.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// The networks of one field: a DGCNN encoder and an MLP head on [feature ‖ pose9].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Points per object cloud the encoders take (paper: 1,024).
    pub points: usize,
    /// Neighbours per point in each EdgeConv graph (DGCNN: 20).
    pub k: usize,
    /// Output channels of the EdgeConv blocks; each block rebuilds the k-NN graph in its
    /// input's feature space (DGCNN's dynamic graph).
    pub edge_channels: Vec<usize>,
    /// Size of the global point-cloud feature (paper: d = 512).
    pub feature: usize,
    /// Fully connected layers of each field's head, output layer included (paper: 20 of
    /// width 256; 8 of 128 run 12x faster on a CPU, which the 50 Hz controller needs).
    pub layers: usize,
    /// Width of the heads' hidden layers (paper: 256).
    pub hidden: usize,
    /// Negative slope of the encoders' LeakyReLU (DGCNN: 0.2).
    pub leaky_slope: f64,
    /// V-hat from the path-length head's output z: "linear" (V = s z: keeps a slope right
    /// down to each goal, where a ReLU head can make a sharp minimum), or "softplus"
    /// (positive, but flat over a basin around each goal: V -> 0 needs z -> -inf).
    pub path_output: PathOutput,
}

/// A checkpoint section read with `key` set to `before` where it is missing: what a
/// checkpoint written before the key existed did, which may not be today's default.
fn section_with<'de, D: serde::Deserializer<'de>, T: serde::de::DeserializeOwned>(
    d: D,
    key: &str,
    before: &str,
) -> std::result::Result<T, D::Error> {
    let mut v = serde_json::Value::deserialize(d)?;
    if let Some(m) = v.as_object_mut() {
        m.entry(key).or_insert(before.into());
    }
    serde_json::from_value(v).map_err(serde::de::Error::custom)
}

/// A checkpoint's `model` section: one written before `path_output` existed used
/// softplus.
pub(crate) fn checkpoint_model<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<ModelConfig, D::Error> {
    section_with(d, "path_output", "softplus")
}

/// The path-length head's output function. Linear (V̂ = s·z, the default) keeps a slope
/// down to the goal, which a ReLU head can make a sharp minimum (near it V̂ may dip a
/// fraction of a millimetre below zero). Softplus keeps V̂ positive, but V̂ → 0 needs
/// z → −∞, so a head fitting the many label-0 poses at the goals settles into the flat
/// tail and leaves V̂ ≈ 0 over a basin around each goal (BENCHMARKS.md: box_a's local
/// minima 5.9 against 4.0 mm from the goals, validation L1 4.0 against 3.6 mm).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PathOutput {
    Softplus,
    Linear,
}

impl PathOutput {
    /// V̂ / s of the head's output `z`.
    pub fn apply(self, z: f32) -> f32 {
        match self {
            PathOutput::Softplus => z.max(0.0) + (-z.abs()).exp().ln_1p(),
            PathOutput::Linear => z,
        }
    }

    /// d(V̂ / s)/dz.
    pub fn derivative(self, z: f32) -> f32 {
        match self {
            PathOutput::Softplus => 1.0 / (1.0 + (-z).exp()),
            PathOutput::Linear => 1.0,
        }
    }
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            points: 1024,
            k: 20,
            edge_channels: vec![64, 64, 128, 256],
            feature: 512,
            layers: 8,
            hidden: 128,
            leaky_slope: 0.2,
            path_output: PathOutput::Linear,
        }
    }
}

impl ModelConfig {
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, why: &str| Err(Error::Config(format!("model.{key}: {why}")));
        if self.points < 2 {
            return bad("points", "must be at least 2");
        }
        if self.k == 0 || self.k > self.points {
            return bad("k", "must be between 1 and model.points");
        }
        if self.edge_channels.is_empty() || self.edge_channels.contains(&0) {
            return bad(
                "edge_channels",
                "must be a non-empty list of positive sizes",
            );
        }
        if self.feature == 0 {
            return bad("feature", "must be positive");
        }
        if self.layers < 2 {
            return bad("layers", "must be at least 2 (input and output layer)");
        }
        if self.hidden == 0 {
            return bad("hidden", "must be positive");
        }
        if !(0.0..1.0).contains(&self.leaky_slope) {
            return bad("leaky_slope", "must be in [0, 1)");
        }
        // Sizes bounded so that what they allocate is an error here, not an abort later:
        // the encoder's k-NN holds points² distances per cloud, each head layers · hidden²
        // weights.
        for (key, v, hi) in [
            ("points", self.points, 16_384),
            ("k", self.k, 1024),
            ("feature", self.feature, 8192),
            ("layers", self.layers, 256),
            ("hidden", self.hidden, 8192),
        ] {
            if v > hi {
                return bad(key, &format!("{v} is more than {hi}"));
            }
        }
        if self.edge_channels.len() > 16 || self.edge_channels.iter().any(|&c| c > 4096) {
            return bad("edge_channels", "at most 16 sizes of at most 4096 each");
        }
        let weights = 2 * self.layers * self.hidden * (self.hidden + 9 + self.feature);
        if weights > Self::MAX_WEIGHTS {
            return bad(
                "hidden",
                &format!(
                    "the heads would hold {weights} weights (model.layers x model.hidden^2; at most {})",
                    Self::MAX_WEIGHTS
                ),
            );
        }
        Ok(())
    }

    /// The most weights the two heads may hold (1 GB of float32).
    pub const MAX_WEIGHTS: usize = 250_000_000;
}

/// How the fields are trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Epochs of `nmf train` (--epochs overrides); a checkpoint is written after each.
    pub epochs: usize,
    /// Adam with PyTorch's semantics: the learning rate (paper: 2e-3) ...
    pub learning_rate: f64,
    /// ... weight decay added to the gradient as an L2 term (paper: 1e-6) ...
    pub weight_decay: f64,
    /// ... the decay rate of the gradient's running mean ...
    pub beta1: f64,
    /// ... and of its running square ...
    pub beta2: f64,
    /// ... and PyTorch's epsilon 1e-8 (burn's default is 1e-5).
    pub epsilon: f64,
    /// Point clouds per step, each a fresh surface sample of a dataset's object. The paper's
    /// batch of 32 counts clouds; on a CPU the encoders dominate a step (a cloud costs as
    /// much as ~1,000 poses), so the default encodes 1 cloud and pairs it with
    /// poses_per_cloud poses. With several datasets, successive steps draw different
    /// objects, and on a CPU one cloud a step still fits best for its cost (more steps for
    /// the same encodings: BENCHMARKS.md "One model for many objects"); several GPUs need
    /// at least one cloud each.
    pub clouds_per_step: usize,
    /// Poses per cloud and step, for each field.
    pub poses_per_cloud: usize,
    /// Share of trajectories (path-length field) and of collision samples held out for
    /// validation.
    pub validation_fraction: f64,
    /// Share of the other trajectories (and collision samples) trained on, drawn by
    /// trajectory with the seed; the validation set does not depend on it (the paper's
    /// training-set fraction ablation: `nmf experiment fraction`).
    pub data_fraction: f64,
    /// Validation poses evaluated per field after each epoch (evenly strided subset).
    pub validation_max: usize,
    /// Training poses per epoch and field (0: one pass over the path-length training set).
    /// The default, 200 steps, checkpoints every few minutes on a CPU.
    pub samples_per_epoch: usize,
    /// The path-length loss weighs a pose with label y (m) by
    /// 1 + near_goal_weight * exp(-y / near_goal_scale): the grasp search needs the field
    /// sharp in the last centimetres before a grasp. 0 is a plain L1.
    pub near_goal_weight: f64,
    /// The label (m) over which that extra weight falls by a factor e.
    pub near_goal_scale: f64,
    /// How the learning rate changes over the run: "cosine" (falls to lr_final_fraction of
    /// learning_rate by the last step) or "constant" (the paper's).
    pub lr_schedule: LrSchedule,
    /// Cosine: the learning rate at the last step, as a fraction of learning_rate.
    pub lr_final_fraction: f64,
    /// Share of the training clouds that are a simulated depth camera's view of the
    /// object (`[camera]`: a random view from `camera.views`, the rest of the object
    /// unseen) instead of a sample of its whole surface, so that the fields work from
    /// what a sensor shows. 0 (the paper's): whole surfaces only.
    pub partial_clouds: f64,
}

/// The learning rate over a run. A constant rate leaves the weights jittering about the
/// optimum at the step size, which blurs the field's minima at the goals; the cosine
/// schedule falls from `learning_rate` to `learning_rate × lr_final_fraction` along half a
/// cosine over all `epochs` of the run, so the last epochs settle. Its position is the
/// step count, so an interrupted run resumes on the same curve; resuming with more epochs
/// stretches the curve from there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    Constant,
    Cosine,
}

impl TrainConfig {
    /// The learning rate of 1-based optimiser step `step` of `total` steps.
    pub fn learning_rate_at(&self, step: u64, total: u64) -> f64 {
        match self.lr_schedule {
            LrSchedule::Constant => self.learning_rate,
            LrSchedule::Cosine => {
                // Step 1 takes the full rate, step `total` the final one.
                let t = if total > 1 {
                    (step.saturating_sub(1)).min(total - 1) as f64 / (total - 1) as f64
                } else {
                    0.0
                };
                let f = self.lr_final_fraction;
                self.learning_rate
                    * (f + (1.0 - f) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos()))
            }
        }
    }
}

/// A checkpoint's `train` section: one written before `lr_schedule` existed trained at a
/// constant rate.
pub(crate) fn checkpoint_train<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<TrainConfig, D::Error> {
    section_with(d, "lr_schedule", "constant")
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 10,
            learning_rate: 2e-3,
            weight_decay: 1e-6,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            clouds_per_step: 1,
            poses_per_cloud: 1024,
            validation_fraction: 0.05,
            data_fraction: 1.0,
            validation_max: 20_000,
            samples_per_epoch: 204_800,
            near_goal_weight: 0.0,
            near_goal_scale: 0.02,
            lr_schedule: LrSchedule::Cosine,
            lr_final_fraction: 0.05,
            partial_clouds: 0.0,
        }
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, why: &str| Err(Error::Config(format!("train.{key}: {why}")));
        if self.epochs == 0 {
            return bad("epochs", "must be at least 1");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad("learning_rate", "must be positive");
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            return bad("weight_decay", "must be non-negative");
        }
        for (key, v) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&v) {
                return bad(key, "must be in [0, 1)");
            }
        }
        if !(self.epsilon > 0.0 && self.epsilon.is_finite()) {
            return bad("epsilon", "must be positive");
        }
        if !(1..=1024).contains(&self.clouds_per_step) {
            return bad("clouds_per_step", "must be in 1 ..= 1024");
        }
        if !(1..=1_048_576).contains(&self.poses_per_cloud) {
            return bad("poses_per_cloud", "must be in 1 ..= 1048576");
        }
        if self.clouds_per_step * self.poses_per_cloud > 4_194_304 {
            return bad(
                "poses_per_cloud",
                "clouds_per_step x poses_per_cloud (poses per step) must be at most 4194304",
            );
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 1.0) {
            return bad("validation_fraction", "must be in (0, 1)");
        }
        if !(self.data_fraction > 0.0 && self.data_fraction <= 1.0) {
            return bad("data_fraction", "must be in (0, 1]");
        }
        if !(1..=100_000_000).contains(&self.validation_max) {
            return bad("validation_max", "must be in 1 ..= 100000000");
        }
        if self.samples_per_epoch > 1_000_000_000 {
            return bad("samples_per_epoch", "must be at most 1000000000");
        }
        if !(self.near_goal_weight >= 0.0 && self.near_goal_weight <= 1000.0) {
            return bad("near_goal_weight", "must be in [0, 1000]");
        }
        if !(self.near_goal_scale > 0.0 && self.near_goal_scale <= 1.0) {
            return bad("near_goal_scale", "must be in (0, 1] (m)");
        }
        if !(self.lr_final_fraction > 0.0 && self.lr_final_fraction <= 1.0) {
            return bad("lr_final_fraction", "must be in (0, 1]");
        }
        if !(0.0..=1.0).contains(&self.partial_clouds) {
            return bad("partial_clouds", "must be in [0, 1]");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_without_path_output_read_as_softplus() {
        // A checkpoint's model section as written before the key existed; a configuration
        // without it takes the default.
        let read =
            |text: &str| checkpoint_model(&mut serde_json::Deserializer::from_str(text)).unwrap();
        assert_eq!(
            read(r#"{"layers": 20, "hidden": 256}"#).path_output,
            PathOutput::Softplus
        );
        assert_eq!(
            read(r#"{"path_output": "linear"}"#).path_output,
            PathOutput::Linear
        );
        let config: ModelConfig = serde_json::from_str(r#"{"layers": 20}"#).unwrap();
        assert_eq!(config.path_output, PathOutput::Linear);
        let round: ModelConfig =
            serde_json::from_str(&serde_json::to_string(&ModelConfig::default()).unwrap()).unwrap();
        assert_eq!(round, ModelConfig::default());
        // Softplus and its derivative; linear is the identity.
        assert!((PathOutput::Softplus.apply(0.0) - 2f32.ln()).abs() < 1e-6);
        assert!((PathOutput::Softplus.derivative(0.0) - 0.5).abs() < 1e-6);
        assert_eq!(PathOutput::Linear.apply(-0.25), -0.25);
    }

    #[test]
    fn the_cosine_schedule_falls_from_the_rate_to_its_final_fraction() {
        let tc = TrainConfig::default();
        assert_eq!(tc.lr_schedule, LrSchedule::Cosine);
        let lr = tc.learning_rate;
        assert!((tc.learning_rate_at(1, 2000) - lr).abs() < 1e-12);
        assert!((tc.learning_rate_at(2000, 2000) - 0.05 * lr).abs() < 1e-12);
        // Half way it is the mean of the two; it never rises, nor leaves the range.
        let mid = tc.learning_rate_at(1000, 1999);
        assert!((mid - 0.525 * lr).abs() < 1e-9, "{mid}");
        let rates: Vec<f64> = (1..=2000).map(|s| tc.learning_rate_at(s, 2000)).collect();
        assert!(rates.windows(2).all(|w| w[1] <= w[0]));
        assert!(tc.learning_rate_at(5000, 2000) >= 0.05 * lr - 1e-12);
        assert_eq!(tc.learning_rate_at(1, 1), lr);
        let constant = TrainConfig {
            lr_schedule: LrSchedule::Constant,
            ..TrainConfig::default()
        };
        assert_eq!(
            constant.learning_rate_at(1500, 2000),
            constant.learning_rate
        );
        assert!(
            TrainConfig {
                lr_final_fraction: 0.0,
                ..tc
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn checkpoints_without_lr_schedule_read_as_constant() {
        let read =
            |text: &str| checkpoint_train(&mut serde_json::Deserializer::from_str(text)).unwrap();
        assert_eq!(read(r#"{"epochs": 3}"#).lr_schedule, LrSchedule::Constant);
        assert_eq!(
            read(r#"{"lr_schedule": "cosine"}"#).lr_schedule,
            LrSchedule::Cosine
        );
    }
}

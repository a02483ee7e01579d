//! The parameters of both fields as named f32 arrays in PyTorch's layout (a linear layer's
//! weight is `[out, in]`), the form they are initialised in, saved in, and read by the
//! fused inference path.
//!
//! Key names, for `F` in `path_length` and `collision`:
//! - `F.encoder.edge{i}.theta.weight` `[c_out, c_in]`: applied to a neighbour x_j;
//! - `F.encoder.edge{i}.phi.weight` `[c_out, c_in]`, `F.encoder.edge{i}.phi.bias`: applied to
//!   the centre x_i. EdgeConv's h(x_i, x_j − x_i) = W·[x_j − x_i ‖ x_i] of the reference DGCNN
//!   is θ = W[:, :c], φ = W[:, c:] − W[:, :c]; with the monotone LeakyReLU after the sum,
//!   max_j LReLU(φ x_i + θ x_j + b) = LReLU(φ x_i + b + max_j θ x_j), so the encoder applies
//!   θ once per point instead of once per edge (k times less work, the same function);
//! - `F.encoder.global.weight` `[feature, Σ c_out]`, `.bias`: the 1×1 convolution before the
//!   max-pool over points;
//! - `F.head.{l}.weight`, `.bias`, l = 0 … layers−1: layer 0 takes [feature ‖ pose9], the last
//!   gives one number.

use std::collections::BTreeMap;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::ModelConfig;

/// The two fields, in the order their parameters are numbered.
pub const FIELDS: [&str; 2] = ["path_length", "collision"];

/// One named array.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

pub type Weights = BTreeMap<String, Array>;

/// Every parameter's name and shape, in a fixed order (which also numbers the parameters
/// for the optimiser state).
pub fn layout(cfg: &ModelConfig) -> Vec<(String, Vec<usize>)> {
    let mut out = Vec::new();
    for field in FIELDS {
        let mut c_in = 3;
        for (i, &c) in cfg.edge_channels.iter().enumerate() {
            let p = format!("{field}.encoder.edge{i}");
            out.push((format!("{p}.theta.weight"), vec![c, c_in]));
            out.push((format!("{p}.phi.weight"), vec![c, c_in]));
            out.push((format!("{p}.phi.bias"), vec![c]));
            c_in = c;
        }
        let cat: usize = cfg.edge_channels.iter().sum();
        out.push((
            format!("{field}.encoder.global.weight"),
            vec![cfg.feature, cat],
        ));
        out.push((format!("{field}.encoder.global.bias"), vec![cfg.feature]));
        for l in 0..cfg.layers {
            let i = if l == 0 { cfg.feature + 9 } else { cfg.hidden };
            let o = if l + 1 == cfg.layers { 1 } else { cfg.hidden };
            out.push((format!("{field}.head.{l}.weight"), vec![o, i]));
            out.push((format!("{field}.head.{l}.bias"), vec![o]));
        }
    }
    out
}

/// Seeded initialisation: Kaiming-uniform for the (Leaky)ReLU layers so a 20-layer head
/// keeps its activation scale, PyTorch's 1/√fan_in bound for the output layer, zero biases.
pub fn init(cfg: &ModelConfig, seed: u64) -> Weights {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let leaky_gain = (2.0 / (1.0 + cfg.leaky_slope * cfg.leaky_slope)).sqrt();
    layout(cfg)
        .into_iter()
        .map(|(name, shape)| {
            let n: usize = shape.iter().product();
            let data = if name.ends_with(".bias") {
                vec![0.0; n]
            } else {
                let fan_in = shape[1] as f64;
                let bound = if name.contains(".encoder.edge") {
                    // θ x_j and φ x_i add up: together they have fan-in 2·c_in.
                    leaky_gain * (3.0 / (2.0 * fan_in)).sqrt()
                } else if name.contains(".encoder.") {
                    leaky_gain * (3.0 / fan_in).sqrt()
                } else if shape[0] == 1 {
                    1.0 / fan_in.sqrt()
                } else {
                    (6.0 / fan_in).sqrt()
                };
                (0..n)
                    .map(|_| rng.random_range(-bound..bound) as f32)
                    .collect()
            };
            (name, Array { shape, data })
        })
        .collect()
}

/// The largest weight magnitude [`check`] accepts: trained heads and encoders stay
/// within ±1, and a weight past this (a flipped exponent bit) makes the fields' answers
/// overflow to infinities.
pub const MAX_WEIGHT: f32 = 1000.0;

/// Checks that `w` holds exactly the parameters of `cfg`, with finite values within
/// ±[`MAX_WEIGHT`].
pub fn check(w: &Weights, cfg: &ModelConfig) -> Result<(), String> {
    let layout = layout(cfg);
    for (name, shape) in &layout {
        let a = w
            .get(name)
            .ok_or_else(|| format!("missing tensor {name:?}"))?;
        if &a.shape != shape {
            return Err(format!(
                "tensor {name:?} has shape {:?}, the architecture needs {shape:?}",
                a.shape
            ));
        }
        if a.data.len() != shape.iter().product::<usize>() {
            return Err(format!("tensor {name:?} has the wrong number of values"));
        }
        if a.data.iter().any(|v| !v.is_finite()) {
            return Err(format!("tensor {name:?} holds NaN or infinite values"));
        }
        if let Some(v) = a.data.iter().find(|v| v.abs() > MAX_WEIGHT) {
            return Err(format!(
                "tensor {name:?} holds {v}, beyond the ±{MAX_WEIGHT} of any trained model (whose weights stay within ±1): the file is corrupted"
            ));
        }
    }
    if w.len() != layout.len() {
        let extra = w
            .keys()
            .find(|k| !layout.iter().any(|(n, _)| n == *k))
            .cloned()
            .unwrap_or_default();
        return Err(format!("unexpected tensor {extra:?}"));
    }
    Ok(())
}

//! The heads' training pass on the CPU, beside burn's autodiff (which GPU backends keep).
//! The forward pass runs the inference kernel (`kernel.rs`: bias preloaded, ReLU
//! applied in registers) on chunks of poses and keeps every layer's outputs; the backward
//! pass sends the outputs' gradients down through the transposed layers with the same
//! kernel, ReLU′ applied as it stores, and forms each layer's weight gradient as GEMMs
//! over the batch, the layers in parallel. A cloud's feature enters through the first
//! layer's bias, as at inference, so the pass also gives the gradient with respect to
//! each feature, which the encoder's backward pass in burn takes from there
//! ([`mod@crate::train`]).
//!
//! The weight gradients sum their chunks in order and the chunks are a fixed number of
//! rows, so the result does not depend on the number of threads.

use std::ops::Range;

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use gemm::Parallelism;

use crate::matmul::matmul;
use rayon::prelude::*;

use crate::infer::{Dense, Layers};
use crate::net::{Head, host};

/// Rows per chunk of the forward and backward passes.
const CHUNK: usize = 256;

struct Chunk {
    cloud: usize,
    rows: Range<usize>,
    /// Each layer's outputs (post-ReLU for the hidden layers), rows padded as the packed
    /// layer's outputs.
    acts: Vec<Vec<f32>>,
}

/// One forward pass of a head over a batch, kept for its backward pass.
pub struct HeadPass {
    /// The first layer's feature part in burn's layout, `[feature, hidden]`.
    feature_weights: Vec<f32>,
    /// The clouds' features, `[clouds, feature]`.
    features: Vec<f32>,
    /// The first layer of each cloud: the pose part, the feature folded into the bias.
    firsts: Vec<Dense>,
    rest: Vec<Dense>,
    poses: Vec<[f32; 9]>,
    chunks: Vec<Chunk>,
    outputs: Vec<f32>,
}

/// The gradients of a loss with respect to a head's parameters and its clouds' features.
pub struct HeadGradients {
    /// Each layer's weight gradient in burn's layout `[in, out]`, and its bias gradient.
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
    /// `[clouds, feature]`.
    pub features: Vec<f32>,
}

impl HeadPass {
    /// The raw outputs of `head` for `poses` (normalised inputs, at least one), pose `i`
    /// belonging to cloud `i / per_cloud`, whose feature is row `i / per_cloud` of
    /// `features`.
    pub fn forward(
        head: &Head,
        features: &[f32],
        poses: Vec<[f32; 9]>,
        per_cloud: usize,
    ) -> HeadPass {
        assert!(!poses.is_empty() && per_cloud > 0, "a pass over some poses");
        let clouds = poses.len().div_ceil(per_cloud);
        let first = &head.layers[0];
        let [fan_in, hidden] = first.weight.val().dims();
        let feature = fan_in - 9;
        assert_eq!(
            features.len(),
            clouds * feature,
            "one feature for each cloud"
        );
        let w0 = host(first.weight.val());
        let b0 = first
            .bias
            .as_ref()
            .map_or(vec![0.0; hidden], |b| host(b.val()));
        // The pose part: burn's rows `feature..`.
        let t = &w0[feature * hidden..];
        let feature_weights = w0[..feature * hidden].to_vec();
        let firsts = features
            .chunks_exact(feature)
            .map(|f| {
                let mut bias = b0.clone();
                for (fi, row) in f.iter().zip(feature_weights.chunks_exact(hidden)) {
                    for (b, w) in bias.iter_mut().zip(row) {
                        *b += fi * w;
                    }
                }
                Dense::float32(t.to_vec(), bias, hidden, 9)
            })
            .collect();
        let rest = head.layers[1..]
            .par_iter()
            .map(|layer| {
                let [fan_in, fan_out] = layer.weight.val().dims();
                let t = host(layer.weight.val());
                let b = layer
                    .bias
                    .as_ref()
                    .map_or(vec![0.0; fan_out], |b| host(b.val()));
                Dense::float32(t, b, fan_out, fan_in)
            })
            .collect();
        let mut chunks: Vec<Chunk> = (0..clouds)
            .flat_map(|cloud| {
                let all = cloud * per_cloud..((cloud + 1) * per_cloud).min(poses.len());
                all.clone().step_by(CHUNK).map(move |s| Chunk {
                    cloud,
                    rows: s..(s + CHUNK).min(all.end),
                    acts: Vec::new(),
                })
            })
            .collect();
        let mut pass = HeadPass {
            feature_weights,
            features: features.to_vec(),
            firsts,
            rest,
            poses,
            chunks: Vec::new(),
            outputs: Vec::new(),
        };
        let outputs: Vec<Vec<f32>> = chunks
            .par_iter_mut()
            .map(|c| {
                let _flush = crate::flush::Flushing::new();
                pass.layers(c.cloud)
                    .forward_chunk(&pass.poses[c.rows.clone()], &mut c.acts, None)
            })
            .collect();
        pass.outputs = outputs.concat();
        pass.chunks = chunks;
        pass
    }

    fn layers(&self, cloud: usize) -> Layers<'_> {
        Layers {
            first: &self.firsts[cloud],
            rest: &self.rest,
        }
    }

    /// The head's raw outputs, one per pose.
    pub fn outputs(&self) -> &[f32] {
        &self.outputs
    }

    /// The gradients of a loss whose gradient with respect to the outputs is `dz`.
    pub fn backward(&self, dz: &[f32]) -> HeadGradients {
        assert_eq!(dz.len(), self.outputs.len(), "one gradient for each output");
        let count = 1 + self.rest.len();
        let layer = |l: usize| {
            if l == 0 {
                &self.firsts[0]
            } else {
                &self.rest[l - 1]
            }
        };
        // Rows of layer `l`'s outputs and of their gradients: padded as the packed layer's
        // outputs, but for the last layer's gradients, `dz` itself.
        let stride = |l: usize| {
            if l == count - 1 {
                1
            } else {
                layer(l).forward.stride()
            }
        };
        // Each chunk's gradients of every layer's outputs (pre-activation), the last
        // layer's one per row.
        let grads: Vec<Vec<Vec<f32>>> = self
            .chunks
            .par_iter()
            .map(|c| {
                let _flush = crate::flush::Flushing::new();
                let rows = c.rows.len();
                let mut g = vec![Vec::new(); count];
                g[count - 1] = dz[c.rows.clone()].to_vec();
                for l in (1..count).rev() {
                    let d = layer(l);
                    let mut gin = vec![0.0f32; rows * d.backward.stride()];
                    d.backward(rows, &g[l], stride(l), &mut gin, Some(&c.acts[l - 1]));
                    g[l - 1] = gin;
                }
                g
            })
            .collect();
        let hidden = self.firsts[0].fan_out;
        let layers: Vec<(Vec<f32>, Vec<f32>)> = (0..count)
            .into_par_iter()
            .map(|l| {
                let _flush = crate::flush::Flushing::new();
                let d = layer(l);
                let (fan_in, fan_out, ldg) = (d.fan_in, d.fan_out, stride(l));
                let mut dw = vec![0.0f32; fan_in * fan_out];
                let mut db = vec![0.0f32; fan_out];
                for (i, (c, g)) in self.chunks.iter().zip(&grads).enumerate() {
                    let (x, ldx) = if l == 0 {
                        (self.poses[c.rows.clone()].as_flattened(), 9)
                    } else {
                        (&c.acts[l - 1][..], stride(l - 1))
                    };
                    accumulate_xt_g(
                        &mut dw,
                        (fan_in, fan_out),
                        c.rows.len(),
                        (x, ldx),
                        (&g[l], ldg),
                        i > 0,
                    );
                    for row in g[l].chunks(ldg).take(c.rows.len()) {
                        for (b, v) in db.iter_mut().zip(row) {
                            *b += v;
                        }
                    }
                }
                (dw, db)
            })
            .collect();
        // The first layer: each cloud's gradient of its folded bias gives the feature
        // part of the weight gradient and the feature's own gradient.
        let feature = self.features.len() / self.firsts.len();
        let mut per_cloud = vec![vec![0.0f32; hidden]; self.firsts.len()];
        for (c, g) in self.chunks.iter().zip(&grads) {
            for row in g[0].chunks(stride(0)).take(c.rows.len()) {
                for (s, v) in per_cloud[c.cloud].iter_mut().zip(row) {
                    *s += v;
                }
            }
        }
        let mut dwf = vec![0.0f32; feature * hidden];
        let mut features = vec![0.0f32; self.features.len()];
        for ((f, df), s) in self
            .features
            .chunks_exact(feature)
            .zip(features.chunks_exact_mut(feature))
            .zip(&per_cloud)
        {
            for (((fi, dfi), dw), w) in f
                .iter()
                .zip(df)
                .zip(dwf.chunks_exact_mut(hidden))
                .zip(self.feature_weights.chunks_exact(hidden))
            {
                let mut acc = 0.0f32;
                for ((dw, w), s) in dw.iter_mut().zip(w).zip(s) {
                    *dw += fi * s;
                    acc += w * s;
                }
                *dfi = acc;
            }
        }
        let mut layers = layers;
        let poses_part = std::mem::take(&mut layers[0].0);
        layers[0].0 = [dwf, poses_part].concat();
        HeadGradients { layers, features }
    }
}

/// `dw (+)= Xᵀ·G`: `dw` `[fan_in, fan_out]` row-major, `x` `rows × fan_in` (`ldx` apart),
/// `g` `rows × fan_out` (`ldg` apart); added to `dw` where `add`.
fn accumulate_xt_g(
    dw: &mut [f32],
    (fan_in, fan_out): (usize, usize),
    rows: usize,
    (x, ldx): (&[f32], usize),
    (g, ldg): (&[f32], usize),
    add: bool,
) {
    matmul(
        (fan_in, fan_out, rows),
        (dw, fan_out, 1),
        add,
        (x, 1, ldx),
        (g, ldg, 1),
        Parallelism::None,
    );
}

impl HeadGradients {
    /// Adds these gradients to `grads` under the parameters of `head`, as tensors on
    /// `device` (the device the optimiser takes gradients on).
    pub fn register(self, head: &Head, grads: &mut GradientsParams, device: &Device) {
        for (layer, (dw, db)) in head.layers.iter().zip(self.layers) {
            let shape = layer.weight.val().dims();
            grads.register(
                layer.weight.id,
                Tensor::<2>::from_data(TensorData::new(dw, shape), device),
            );
            if let Some(b) = &layer.bias {
                let n = db.len();
                grads.register(
                    b.id,
                    Tensor::<1>::from_data(TensorData::new(db, [n]), device),
                );
            }
        }
    }
}

//! Inference for the controller. The cloud is encoded once per object (burn); its feature
//! and the input normalisation are folded into the first layer of each head, which then
//! takes the 9 pose numbers alone. Poses are evaluated by a fused f32 kernel — GEMM with
//! the bias preloaded, then ReLU, layer after layer, on chunks of poses in parallel — that
//! also back-propagates to the pose for the gradient of the grasp cost. Subnormal numbers
//! compute as zeros there (flush-to-zero and denormals-are-zero, set per chunk). On CPUs
//! with AVX-512 BF16, [`Precision::Bf16`] runs the hidden layers of [`Embedded::query`] in
//! bfloat16 (see `kernel.rs`); the gradients stay in float32.

use std::cell::RefCell;
use std::path::Path;

use burn::tensor::{Device, Int, Tensor, TensorData};
use gemm::Parallelism;

use crate::matmul::matmul;
use rayon::prelude::*;

use crate::checkpoint::{self, Description};
use crate::config::ModelConfig;
use crate::kernel::{Epilogue, Out, Packed, PackedBf16};
use crate::net::Fields;
use crate::weights::{FIELDS, Weights};
use crate::{Error, Result};

/// What both fields say about one pose.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Prediction {
    /// Predicted remaining path length (metres of keypoint travel, as the labels).
    pub path_length: f32,
    /// Predicted probability that the gripper collides with the object.
    pub collision: f32,
}

/// What both fields say about one pose, and whether the pose lies in the region the
/// model was trained on (outside it the answers are extrapolation).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Answer {
    pub prediction: Prediction,
    pub in_training_region: bool,
}

/// The grasp cost of ARCHITECTURE.md at one pose, C = V̂ + w_c·[p̂ ≥ τ], with its gradient
/// with respect to the 9 pose numbers (the indicator is flat, so that is ∂V̂/∂pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspCost {
    pub cost: f32,
    pub prediction: Prediction,
    pub gradient: [f32; 9],
}

/// The arithmetic of the heads' hidden layers in [`Embedded::query`]: float32, or
/// bfloat16 weights and inputs with float32 sums (twice the multiply-adds an instruction
/// on CPUs with AVX-512 BF16; elsewhere it computes as float32). The first layer (the
/// pose's 9 numbers) and the output layer stay float32, and so do the gradients.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    #[default]
    F32,
    Bf16,
}

impl Precision {
    /// The arithmetic that runs on this CPU when this one is asked for.
    pub fn on_this_cpu(self) -> Precision {
        match self {
            Precision::Bf16 if crate::kernel::has_bf16() => Precision::Bf16,
            _ => Precision::F32,
        }
    }
}

/// A trained model ready to embed clouds.
pub struct ValueField {
    pub description: Description,
    weights: Weights,
    fields: Fields,
    device: Device,
}

pub(crate) struct Dense {
    /// The weights transposed, `[in, out]` row-major (burn's layout).
    pub t: Vec<f32>,
    pub b: Vec<f32>,
    pub fan_in: usize,
    pub fan_out: usize,
    /// The weights packed for [`kernel`]: `w` with the bias, and `wᵀ` for the backward
    /// pass; `w` in bfloat16 where the CPU computes with it.
    pub forward: Packed,
    pub backward: Packed,
    pub bf16: Option<PackedBf16>,
}

impl Dense {
    /// The layer `w` `[out, in]`, `b`, packed for float32 and, where the CPU has it,
    /// bfloat16.
    pub fn new(w: Vec<f32>, b: Vec<f32>, fan_out: usize, fan_in: usize) -> Dense {
        let mut t = vec![0.0f32; w.len()];
        for o in 0..fan_out {
            for i in 0..fan_in {
                t[i * fan_out + o] = w[o * fan_in + i];
            }
        }
        Dense {
            bf16: crate::kernel::has_bf16().then(|| PackedBf16::new(&w, &b, fan_out, fan_in)),
            ..Dense::float32(t, b, fan_out, fan_in)
        }
    }

    /// The layer packed for float32 alone, from its transposed weights `t` `[in, out]`.
    pub fn float32(t: Vec<f32>, b: Vec<f32>, fan_out: usize, fan_in: usize) -> Dense {
        Dense {
            forward: Packed::from_transposed(&t, Some(&b), fan_out, fan_in),
            backward: Packed::new(&t, None, fan_in, fan_out),
            bf16: None,
            t,
            b,
            fan_in,
            fan_out,
        }
    }

    /// `gin = g·W` for `rows` gradients `g` (`ldg` apart) of this layer's outputs: the
    /// gradients of its inputs, zero where `mask` (the layer below's outputs, laid out as
    /// `gin`) is not positive.
    pub fn backward(
        &self,
        rows: usize,
        g: &[f32],
        ldg: usize,
        gin: &mut [f32],
        mask: Option<&[f32]>,
    ) {
        let epilogue = mask.map_or(Epilogue::None, Epilogue::Mask);
        let ldi = self.backward.stride();
        if self
            .backward
            .forward(rows, g, ldg, Out::F32(gin), epilogue)
            .is_none()
        {
            dense_backward(self, rows, g, ldg, gin, ldi);
            epilogue.apply(gin);
        }
    }
}

/// A head with its cloud feature and the input normalisation folded into layer 0.
struct FoldedHead {
    layers: Vec<Dense>,
}

/// Both heads for one embedded cloud.
pub struct Embedded {
    path_length: FoldedHead,
    collision: FoldedHead,
    scale: f32,
    output: crate::config::PathOutput,
}

/// Poses per chunk of the fused kernel: at least two chunks per thread for small
/// batches, at most 512 rows (measured for 15,000 poses on 2 cores: 64 rows 932 ms,
/// 128 875 ms, 512 830 ms, 2,048 825 ms).
fn chunk_rows(n: usize) -> usize {
    n.div_ceil(2 * rayon::current_num_threads())
        .clamp(INLINE_POSES, 512)
}

/// Batches of at most this many poses (one chunk) run on the caller's thread: for the
/// descent guide's one pose a call, a trip to the thread pool costs more than the work.
const INLINE_POSES: usize = 32;

/// `f` on each chunk of `poses`, in parallel unless there is only one.
fn by_chunks<T: Send>(
    poses: &[[f32; 9]],
    f: impl Fn(&[[f32; 9]]) -> Vec<T> + Sync + Send,
) -> Vec<T> {
    if poses.len() <= INLINE_POSES {
        return f(poses);
    }
    poses
        .par_chunks(chunk_rows(poses.len()))
        .flat_map_iter(f)
        .collect()
}

/// `a` and `b` (the two heads on `n` poses), in parallel unless `n` is one chunk.
fn both<A: Send, B: Send>(
    n: usize,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if n <= INLINE_POSES {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}

impl ValueField {
    /// Loads a model directory (see [`checkpoint`]).
    pub fn load(dir: &Path) -> Result<ValueField> {
        let (description, weights) = checkpoint::load(dir)?;
        Ok(ValueField::new(description, weights))
    }

    /// The object the model was trained on (its first dataset's; a checked description
    /// names at least one): its name or mesh path, and the scale it was used at.
    pub fn training_object(&self) -> (String, f64) {
        let d = &self.description.datasets[0];
        (d.object.clone(), d.scale)
    }

    /// The seed that drew the grasp set of the model's dataset of `object` (a name or
    /// mesh path as the dataset names it), when recorded; None for an object the model
    /// was not trained on.
    pub fn grasp_seed(&self, object: &str) -> Option<u64> {
        self.description
            .datasets
            .iter()
            .find(|d| d.object == object)
            .and_then(|d| d.seed)
    }

    /// From a description and weights that belong together.
    pub fn new(description: Description, weights: Weights) -> ValueField {
        let device = Device::flex();
        let fields = Fields::from_weights(&weights, &description.model, &device);
        ValueField {
            description,
            weights,
            fields,
            device,
        }
    }

    /// A field of architecture `model` with seeded initial weights and unit
    /// normalisation: untrained, for benchmarks and tests of what only depends on the
    /// architecture (speed, shapes).
    pub fn untrained(model: &ModelConfig, seed: u64) -> ValueField {
        let normalisation = crate::data::Normalisation {
            translation_mean: [0.0; 3],
            translation_std: [0.1; 3],
            path_length_scale: 0.3,
            translation_range: None,
        };
        let description = Description::untrained(
            model.clone(),
            crate::TrainConfig::default(),
            seed,
            normalisation,
            Vec::new(),
        );
        ValueField::new(description, crate::weights::init(model, seed))
    }

    pub fn config(&self) -> &ModelConfig {
        &self.description.model
    }

    /// The parameters of both fields, as loaded (PyTorch's layout, [`crate::weights`]).
    pub fn weights(&self) -> &Weights {
        &self.weights
    }

    /// Encodes a cloud (object frame, at least `k` points; the model was trained on
    /// `points`) and folds it into both heads.
    pub fn embed(&self, cloud: &[[f32; 3]]) -> Result<Embedded> {
        let cfg = &self.description.model;
        if cloud.len() < cfg.k {
            return Err(Error::Data(format!(
                "a cloud of {} points is too small (the model's k is {})",
                cloud.len(),
                cfg.k
            )));
        }
        if cloud.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Data("the cloud holds NaN or infinite values".into()));
        }
        let t = cloud_tensor(&[cloud], &self.device);
        let features = [&self.fields.path_length, &self.fields.collision]
            .map(|f| crate::net::host(f.encoder.forward(t.clone(), cfg)));
        Ok(Embedded {
            path_length: self.fold(FIELDS[0], &features[0]),
            collision: self.fold(FIELDS[1], &features[1]),
            scale: self.description.normalisation.path_length_scale,
            output: self.description.model.path_output,
        })
    }

    /// Encodes a fresh surface sample of `object` of the model's size.
    pub fn embed_object(&self, object: &nmf_core::Object, seed: u64) -> Result<Embedded> {
        self.embed(&crate::data::cloud(
            object,
            self.description.model.points,
            seed,
        ))
    }

    /// Encodes what `camera` sees of `object` from `view` (object frame), resampled to
    /// the model's size ([`crate::data::view_cloud`]).
    pub fn embed_view(
        &self,
        object: &nmf_core::Object,
        camera: &nmf_core::camera::Camera,
        view: &nmf_core::camera::View,
        seed: u64,
    ) -> Result<Embedded> {
        self.embed(&crate::data::view_cloud(
            object,
            camera,
            view,
            self.description.model.points,
            seed,
        )?)
    }

    fn fold(&self, field: &str, feature: &[f32]) -> FoldedHead {
        let cfg = &self.description.model;
        let norm = &self.description.normalisation;
        let mut layers = Vec::with_capacity(cfg.layers);
        for l in 0..cfg.layers {
            let w = &self.weights[&format!("{field}.head.{l}.weight")];
            let b = &self.weights[&format!("{field}.head.{l}.bias")].data;
            let (fan_out, fan_in) = (w.shape[0], w.shape[1]);
            if l > 0 {
                layers.push(Dense::new(w.data.clone(), b.clone(), fan_out, fan_in));
                continue;
            }
            // W·[f ‖ (p − μ)/σ] + b = W_p'·p + (b + W_f·f − W_p'·μ), W_p' = W_p / σ.
            let f = fan_in - 9;
            let mut wp = vec![0.0f32; fan_out * 9];
            let mut bias = b.clone();
            for o in 0..fan_out {
                let row = &w.data[o * fan_in..(o + 1) * fan_in];
                let mut acc = 0.0f64;
                for (wi, fi) in row[..f].iter().zip(feature) {
                    acc += (*wi as f64) * (*fi as f64);
                }
                for j in 0..9 {
                    let (mean, std) = if j >= 6 {
                        (norm.translation_mean[j - 6], norm.translation_std[j - 6])
                    } else {
                        (0.0, 1.0)
                    };
                    let v = row[f + j] / std;
                    wp[o * 9 + j] = v;
                    acc -= (v as f64) * (mean as f64);
                }
                bias[o] += acc as f32;
            }
            layers.push(Dense::new(wp, bias, fan_out, 9));
        }
        FoldedHead { layers }
    }

    /// The plain burn forward (no folding), for checks: predictions for `poses` with the
    /// feature of `cloud`.
    pub fn forward_plain(&self, cloud: &[[f32; 3]], poses: &[[f32; 9]]) -> Vec<Prediction> {
        let cfg = &self.description.model;
        let norm = &self.description.normalisation;
        let inputs: Vec<f32> = poses.iter().flat_map(|p| norm.input(p)).collect();
        let x = Tensor::<2>::from_data(TensorData::new(inputs, [poses.len(), 9]), &self.device);
        let cloud_of = Tensor::<1, Int>::zeros([poses.len()], &self.device);
        let out = |f: &crate::net::Field| -> Vec<f32> {
            let z = f.forward(
                cloud_tensor(&[cloud], &self.device),
                cloud_of.clone(),
                x.clone(),
                cfg,
            );
            crate::net::host(z)
        };
        let v = out(&self.fields.path_length);
        let c = out(&self.fields.collision);
        v.iter()
            .zip(&c)
            .map(|(&v, &c)| Prediction {
                path_length: cfg.path_output.apply(v) * norm.path_length_scale,
                collision: sigmoid(c),
            })
            .collect()
    }
}

/// Clouds `[B][N][3]` as a `[B, N, 3]` tensor.
pub(crate) fn cloud_tensor(clouds: &[&[[f32; 3]]], device: &Device) -> Tensor<3> {
    let n = clouds[0].len();
    let data: Vec<f32> = clouds
        .iter()
        .flat_map(|c| c.iter().flatten().copied())
        .collect();
    Tensor::<3>::from_data(TensorData::new(data, [clouds.len(), n, 3]), device)
}

fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + (-z).exp())
}

/// `out[r · ldo + o] = b[o] + Σ x[r · ldx + j] · w[o, j]` through `gemm`, where the
/// packed kernel does not run.
fn dense_forward(d: &Dense, rows: usize, x: &[f32], ldx: usize, out: &mut [f32], ldo: usize) {
    let (k, n) = (d.fan_in, d.fan_out);
    for r in out.chunks_exact_mut(ldo).take(rows) {
        r[..n].copy_from_slice(&d.b);
    }
    matmul(
        (rows, n, k),
        (out, ldo, 1),
        true,
        (x, ldx, 1),
        (&d.t, n, 1),
        Parallelism::None,
    );
}

/// `gin[r · ldi + j] = Σ g[r · ldg + o] · w[o, j]` through `gemm`.
fn dense_backward(d: &Dense, rows: usize, g: &[f32], ldg: usize, gin: &mut [f32], ldi: usize) {
    let (k, n) = (d.fan_in, d.fan_out);
    matmul(
        (rows, k, n),
        (gin, ldi, 1),
        false,
        (g, ldg, 1),
        (&d.t, 1, n),
        Parallelism::None,
    );
}

/// `v` at least `n` long (a buffer only ever overwritten: what it held stays).
fn grow<T: Clone + Default>(v: &mut Vec<T>, n: usize) {
    if v.len() < n {
        v.resize(n, T::default());
    }
}

thread_local! {
    /// Each thread's layer outputs for [`Layers::forward_chunk`], kept from chunk to
    /// chunk: every call overwrites them, so they are not allocated and zero-filled anew.
    static ACTIVATIONS: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
    /// The same for layer outputs kept as bfloat16 pairs ([`Precision::Bf16`]).
    static PAIRS: RefCell<Vec<Vec<u32>>> = const { RefCell::new(Vec::new()) };
}

/// A head's layers: the first and the rest (in training, each cloud has a first layer of
/// its own, its feature folded into the bias).
pub(crate) struct Layers<'a> {
    pub first: &'a Dense,
    pub rest: &'a [Dense],
}

impl Layers<'_> {
    fn len(&self) -> usize {
        1 + self.rest.len()
    }

    /// Raw outputs for one chunk; layer `l`'s output (post-ReLU for hidden layers, rows
    /// padded as the packed layer's outputs) is left in `acts[l]`, which may be longer
    /// (an earlier, larger chunk's) and is only ever overwritten — but for the layers
    /// whose outputs the next layer reads as bfloat16 (`pairs`, given where the CPU has
    /// it: all but the last two layers), which leave theirs in `pairs[l]`. The caller
    /// flushes subnormals on the thread.
    pub fn forward_chunk(
        &self,
        poses: &[[f32; 9]],
        acts: &mut Vec<Vec<f32>>,
        mut pairs: Option<&mut Vec<Vec<u32>>>,
    ) -> Vec<f32> {
        let rows = poses.len();
        let count = self.len();
        if acts.len() < count {
            acts.resize_with(count, Vec::new);
        }
        if let Some(p) = pairs.as_deref_mut().filter(|p| p.len() < count) {
            p.resize_with(count, Vec::new);
        }
        let last = count - 1;
        let mut ldx = 9;
        for (l, d) in std::iter::once(self.first).chain(self.rest).enumerate() {
            let ldo = d.forward.stride();
            let epilogue = if l < last {
                Epilogue::Relu
            } else {
                Epilogue::None
            };
            let reads_pairs = pairs.is_some() && (1..last).contains(&l);
            let writes_pairs = pairs.is_some() && l + 2 <= last;
            let (below, rest) = acts.split_at_mut(l);
            let (pairs_below, pairs_out) = match pairs.as_deref_mut() {
                Some(p) => {
                    let (below, rest) = p.split_at_mut(l);
                    (&*below, rest.first_mut())
                }
                None => (&[][..], None),
            };
            let y = &mut rest[0];
            let out = match pairs_out.filter(|_| writes_pairs) {
                Some(p) => {
                    grow(p, rows * ldo / 2);
                    Out::Bf16(&mut p[..rows * ldo / 2])
                }
                None => {
                    grow(y, rows * ldo);
                    Out::F32(&mut y[..rows * ldo])
                }
            };
            let x = below.last().map_or(poses.as_flattened(), |a| &a[..]);
            let done = if reads_pairs {
                let packed = d
                    .bf16
                    .as_ref()
                    .expect("bfloat16 weights where the CPU has it");
                packed.forward(rows, &pairs_below[l - 1], ldx / 2, out, epilogue)
            } else {
                d.forward.forward(rows, x, ldx, out, epilogue)
            };
            if done.is_none() {
                // Neither kernel runs on this CPU, so neither does bfloat16.
                assert!(
                    !reads_pairs && !writes_pairs,
                    "AVX-512 BF16 where pairs are given"
                );
                let y = &mut y[..rows * ldo];
                dense_forward(d, rows, x, ldx, y, ldo);
                epilogue.apply(y);
            }
            ldx = ldo;
        }
        acts[last]
            .chunks_exact(ldx)
            .take(rows)
            .map(|r| r[0])
            .collect()
    }
}

impl FoldedHead {
    fn stack(&self) -> Layers<'_> {
        Layers {
            first: &self.layers[0],
            rest: &self.layers[1..],
        }
    }

    /// Outputs for all poses, the hidden layers in `precision`.
    fn forward(&self, poses: &[[f32; 9]], precision: Precision) -> Vec<f32> {
        let bf16 = precision.on_this_cpu() == Precision::Bf16 && self.layers.len() > 2;
        by_chunks(poses, |c| {
            let _flush = crate::flush::Flushing::new();
            ACTIVATIONS.with_borrow_mut(|acts| {
                if bf16 {
                    PAIRS.with_borrow_mut(|pairs| self.stack().forward_chunk(c, acts, Some(pairs)))
                } else {
                    self.stack().forward_chunk(c, acts, None)
                }
            })
        })
    }

    /// Outputs and the gradient of `weight(z)·z`-shaped costs: `dz` maps each raw output
    /// to ∂cost/∂z; the result is ∂cost/∂pose.
    fn forward_backward(
        &self,
        poses: &[[f32; 9]],
        dz: impl Fn(f32) -> f32 + Sync + Send,
    ) -> Vec<(f32, [f32; 9])> {
        by_chunks(poses, |c| {
            let _flush = crate::flush::Flushing::new();
            let rows = c.len();
            ACTIVATIONS.with_borrow_mut(|acts| {
                let z = self.stack().forward_chunk(c, acts, None);
                let mut g: Vec<f32> = z.iter().map(|&z| dz(z)).collect();
                let mut ldg = 1;
                for l in (0..self.layers.len()).rev() {
                    let d = &self.layers[l];
                    let mut gin = vec![0.0f32; rows * d.backward.stride()];
                    // ReLU′ of the layer below, from its output.
                    let mask = l.checked_sub(1).map(|b| &acts[b][..]);
                    d.backward(rows, &g, ldg, &mut gin, mask);
                    g = gin;
                    ldg = d.backward.stride();
                }
                z.into_iter()
                    .enumerate()
                    .map(|(r, z)| (z, std::array::from_fn(|j| g[r * ldg + j])))
                    .collect::<Vec<_>>()
            })
        })
    }
}

/// The fields of `embedded` at gripper poses in the object frame, each said to lie in the
/// training region of `normalisation` or not. The fields compute in float32: a pose
/// beyond its range is an error, not an answer computed from infinities.
pub fn answer(
    embedded: &Embedded,
    normalisation: &crate::data::Normalisation,
    poses: &[nmf_core::Pose],
) -> Result<Vec<Answer>> {
    let inputs = poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let t = p.translation.vector;
            if t.iter().any(|v| !v.is_finite() || v.abs() > f64::from(f32::MAX)) {
                return Err(Error::Pose(format!(
                    "pose {i}: translation [{}, {}, {}] is not finite or overflows float32, the fields' precision",
                    t.x, t.y, t.z
                )));
            }
            Ok(pose9(p))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(embedded
        .query(&inputs)
        .into_iter()
        .zip(poses)
        .map(|(prediction, p)| {
            let t = p.translation.vector;
            Answer {
                prediction,
                in_training_region: normalisation.in_training_region([t.x, t.y, t.z]),
            }
        })
        .collect())
}

impl Embedded {
    /// Floating-point operations of one pose through both heads (a multiply and an add
    /// per weight): the work [`Embedded::query`] does per pose.
    pub fn flops_per_pose(&self) -> f64 {
        [&self.path_length, &self.collision]
            .iter()
            .flat_map(|h| &h.layers)
            .map(|d| 2.0 * (d.fan_in * d.fan_out) as f64)
            .sum()
    }

    /// Both predictions for every pose (9 numbers each, object frame), in float32.
    pub fn query(&self, poses: &[[f32; 9]]) -> Vec<Prediction> {
        self.query_in(poses, Precision::F32)
    }

    /// [`Embedded::query`] with the hidden layers in `precision` (as
    /// [`Precision::on_this_cpu`] makes it).
    pub fn query_in(&self, poses: &[[f32; 9]], precision: Precision) -> Vec<Prediction> {
        let (v, c) = both(
            poses.len(),
            || self.path_length.forward(poses, precision),
            || self.collision.forward(poses, precision),
        );
        v.iter()
            .zip(&c)
            .map(|(&v, &c)| Prediction {
                path_length: self.output.apply(v) * self.scale,
                collision: sigmoid(c),
            })
            .collect()
    }

    /// The grasp cost C = V̂ + w_c·[p̂ ≥ τ] and its gradient with respect to the pose.
    pub fn grasp_cost(
        &self,
        poses: &[[f32; 9]],
        collision_weight: f32,
        threshold: f32,
    ) -> Vec<GraspCost> {
        let (scale, output) = (self.scale, self.output);
        let (v, c) = both(
            poses.len(),
            || {
                self.path_length
                    .forward_backward(poses, |z| output.derivative(z) * scale)
            },
            || self.collision.forward(poses, Precision::F32),
        );
        v.into_iter()
            .zip(c)
            .map(|((z, gradient), c)| {
                let prediction = Prediction {
                    path_length: output.apply(z) * scale,
                    collision: sigmoid(c),
                };
                let hit = if prediction.collision >= threshold {
                    collision_weight
                } else {
                    0.0
                };
                GraspCost {
                    cost: prediction.path_length + hit,
                    prediction,
                    gradient,
                }
            })
            .collect()
    }
}

/// The 9 pose numbers of a gripper pose in the object frame.
pub fn pose9(pose: &nmf_core::Pose) -> [f32; 9] {
    nmf_core::se3::pose_to_vec9(pose).map(|v| v as f32)
}

/// A gradient with respect to the 9 pose numbers as one with respect to a twist: the
/// translation (object frame) and a rotation ω applied on the left, R ← exp(\[ω\]×)·R.
pub fn twist_gradient(pose: &[f32; 9], gradient: &[f32; 9]) -> [f32; 6] {
    let cross = |a: &[f32], b: &[f32]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    // ∂(g·(ω×c))/∂ω = c×g for each rotation column c.
    let r1 = cross(&pose[0..3], &gradient[0..3]);
    let r2 = cross(&pose[3..6], &gradient[3..6]);
    [
        gradient[6],
        gradient[7],
        gradient[8],
        r1[0] + r2[0],
        r1[1] + r2[1],
        r1[2] + r2[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flush::tiny_product;

    #[test]
    fn the_packed_kernel_agrees_with_gemm() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut random =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        // Shapes off the panel and block sizes: 37 outputs, 23 inputs, 13 rows.
        let (n, k, rows) = (37, 23, 13);
        let (w, b) = (random(n * k), random(n));
        let d = Dense::new(w.clone(), b.clone(), n, k);
        let (ldx, ldo) = (k + 2, d.forward.stride());
        let x = random(rows * ldx);
        let mut want = vec![0.0; rows * ldo];
        dense_forward(&d, rows, &x, ldx, &mut want, ldo);
        let mut got = vec![0.0; rows * ldo];
        let close = |a: &[f32], b: &[f32], cols: usize, ld: usize| {
            for r in 0..rows {
                for c in 0..cols {
                    let (a, b) = (a[r * ld + c], b[r * ld + c]);
                    assert!(
                        (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                        "{r},{c}: {a} vs {b}"
                    );
                }
            }
        };
        // The gemm path itself, against the sums written out.
        let mut sums = vec![0.0; rows * ldo];
        for r in 0..rows {
            for o in 0..n {
                sums[r * ldo + o] =
                    b[o] + (0..k).map(|i| x[r * ldx + i] * w[o * k + i]).sum::<f32>();
            }
        }
        close(&want, &sums, n, ldo);
        if d.forward
            .forward(rows, &x, ldx, Out::F32(&mut got), Epilogue::None)
            .is_none()
        {
            return; // neither AVX-512 nor AVX2 with FMA: only the gemm path runs here
        }
        close(&got, &want, n, ldo);
        d.forward
            .forward(rows, &x, ldx, Out::F32(&mut got), Epilogue::Relu)
            .unwrap();
        Epilogue::Relu.apply(&mut want);
        close(&got, &want, n, ldo);
        // Backward: gin = g·w, masked where the activation below is not positive.
        let ldi = d.backward.stride();
        let g = random(rows * ldo);
        let acts = random(rows * ldi);
        let mut want = vec![0.0; rows * ldi];
        dense_backward(&d, rows, &g, ldo, &mut want, ldi);
        for r in 0..rows {
            for i in 0..k {
                sums[r * ldi + i] = (0..n).map(|o| g[r * ldo + o] * w[o * k + i]).sum::<f32>();
            }
        }
        close(&want, &sums, k, ldi);
        Epilogue::Mask(&acts).apply(&mut want);
        let mut got = vec![0.0; rows * ldi];
        d.backward
            .forward(rows, &g, ldo, Out::F32(&mut got), Epilogue::Mask(&acts))
            .unwrap();
        close(&got, &want, k, ldi);
    }

    #[test]
    fn the_bfloat16_kernel_sums_the_rounded_products() {
        use crate::kernel::{has_bf16, to_bf16_pairs};
        use rand::{RngExt, SeedableRng};
        if !has_bf16() {
            return; // no AVX-512 BF16: Precision::Bf16 computes as f32 here
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut random =
            |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
        // An odd number of inputs (a half-empty last pair), outputs and rows off the
        // panel and block sizes.
        let (n, k, rows) = (37, 23, 13);
        let d = Dense::new(random(n * k), random(n), n, k);
        let packed = d.bf16.as_ref().unwrap();
        let (ldx, ldo) = (k + 3, d.forward.stride());
        let pairs = ldx.div_ceil(2);
        let x = random(rows * ldx);
        let round = |v: f32| half::bf16::from_f32(v).to_f32();
        for relu in [false, true] {
            let epilogue = if relu { Epilogue::Relu } else { Epilogue::None };
            let mut got = vec![0.0; rows * ldo];
            packed
                .forward(
                    rows,
                    &to_bf16_pairs(&x, rows, ldx, k, pairs),
                    pairs,
                    Out::F32(&mut got),
                    epilogue,
                )
                .unwrap();
            for r in 0..rows {
                for o in 0..ldo {
                    // The products of the rounded numbers are exact in f32; only the
                    // order of the sums differs.
                    let mut want = if o < n { d.b[o] as f64 } else { 0.0 };
                    for i in (0..k).filter(|_| o < n) {
                        want += (round(x[r * ldx + i]) * round(d.t[i * n + o])) as f64;
                    }
                    if relu {
                        want = want.max(0.0);
                    }
                    let g = got[r * ldo + o] as f64;
                    assert!(
                        (g - want).abs() <= 1e-5 * (1.0 + want.abs()),
                        "{r},{o}: {g} vs {want}"
                    );
                }
            }
        }
        // A float32 layer storing bfloat16 pairs stores its own outputs, rounded.
        let mut f32_out = vec![0.0; rows * ldo];
        d.forward
            .forward(rows, &x, ldx, Out::F32(&mut f32_out), Epilogue::Relu)
            .unwrap();
        let mut stored = vec![0u32; rows * ldo / 2];
        d.forward
            .forward(rows, &x, ldx, Out::Bf16(&mut stored), Epilogue::Relu)
            .unwrap();
        assert_eq!(stored, to_bf16_pairs(&f32_out, rows, ldo, ldo, ldo / 2));
    }

    #[test]
    fn the_kernel_computes_subnormal_products_as_zeros_and_leaves_the_caller_as_it_was() {
        // Every product is 1e-40, below f32's normal range: flushed, the output is the bias.
        let head = FoldedHead {
            layers: vec![Dense::new(vec![1e-20; 9], vec![0.0], 1, 9)],
        };
        let out = head.forward(&[[1e-20f32; 9]; 4], Precision::F32);
        if cfg!(any(target_arch = "x86_64", target_arch = "aarch64")) {
            assert_eq!(out, vec![0.0; 4]);
        }
        let (out, gradient) = head.forward_backward(&[[1e-20f32; 9]], |_| 1.0)[0];
        if cfg!(any(target_arch = "x86_64", target_arch = "aarch64")) {
            assert_eq!(out, 0.0);
        }
        assert_eq!(gradient, [1e-20; 9]);
        assert!(tiny_product() > 0.0);
    }
}

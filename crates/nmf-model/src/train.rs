//! Training both fields: each step encodes a few fresh surface samples of the objects and
//! pairs each cloud with many poses (encoding a cloud costs far more than a pose); L1 on
//! the normalised path length, binary cross-entropy on the collision logits; one Adam
//! (PyTorch semantics) over both fields' parameters. On the CPU the heads' gradients come
//! from their own pass ([`crate::backprop`]) and the encoders' from burn's autodiff,
//! started at the features' gradients; on other devices burn's autodiff forms both. Every
//! step's randomness derives from the seed and the step number, so a resumed run equals
//! an uninterrupted one.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, MultiGradientsParams};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::backprop::{HeadGradients, HeadPass};
use crate::checkpoint::{self, Description};
use crate::config::{ModelConfig, TrainConfig};
use crate::data::{self, Normalisation, ObjectData, Samples};
use crate::device::DeviceKind;
use crate::infer::{ValueField, cloud_tensor};
use crate::metrics::{classification, quantile};
use crate::net::{Fields, Head, host};
use crate::weights;
use crate::{Error, Result};
use nmf_core::seed::mix;

/// What `train` is asked to do.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Dataset directories, one object each.
    pub data: Vec<PathBuf>,
    /// Model directory (checkpoints go there every epoch).
    pub out: PathBuf,
    pub model: ModelConfig,
    pub train: TrainConfig,
    pub seed: u64,
    /// The depth camera of the partial clouds (`train.partial_clouds`).
    pub camera: nmf_core::camera::Camera,
    /// burn devices; with several (GPUs), each step's clouds are split among them and
    /// their gradients summed (burn's multi-device step), weighted so the update equals
    /// one device's.
    pub devices: Vec<DeviceKind>,
    /// Continue from the checkpoint in `out` up to `train.epochs`.
    pub resume: bool,
}

/// One epoch's figures (a row of `metrics.csv`). Path lengths in metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    pub epoch: usize,
    pub steps: u64,
    pub samples: u64,
    /// Training time so far (all epochs, validation included).
    pub seconds: f64,
    pub train_path_l1: f64,
    pub train_collision_bce: f64,
    pub val_path_l1: f64,
    pub val_path_l1_p50: f64,
    pub val_path_l1_p90: f64,
    pub val_path_l1_p99: f64,
    /// L1 of predicting the training mean for every validation pose.
    pub val_mean_predictor_l1: f64,
    /// L1 over the validation waypoints within [`NEAR_GOAL`] of a grasp (label below it),
    /// where the grasp search needs the field sharp; 0 when there are none.
    #[serde(default)]
    pub val_near_path_l1: f64,
    pub val_collision_bce: f64,
    pub val_collision_accuracy: f64,
    pub val_collision_precision: f64,
    pub val_collision_recall: f64,
    pub val_collision_auroc: f64,
}

const CSV_HEADER: &str = "epoch,steps,samples,seconds,train_path_l1,train_collision_bce,val_path_l1,val_path_l1_p50,val_path_l1_p90,val_path_l1_p99,val_mean_predictor_l1,val_collision_bce,val_collision_accuracy,val_collision_precision,val_collision_recall,val_collision_auroc,val_near_path_l1";

/// Labels below this (m) count as near a grasp for [`EpochMetrics::val_near_path_l1`].
pub const NEAR_GOAL: f32 = 0.02;

impl EpochMetrics {
    fn csv(&self) -> String {
        format!(
            "{},{},{},{:.3},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            self.epoch,
            self.steps,
            self.samples,
            self.seconds,
            self.train_path_l1,
            self.train_collision_bce,
            self.val_path_l1,
            self.val_path_l1_p50,
            self.val_path_l1_p90,
            self.val_path_l1_p99,
            self.val_mean_predictor_l1,
            self.val_collision_bce,
            self.val_collision_accuracy,
            self.val_collision_precision,
            self.val_collision_recall,
            self.val_collision_auroc,
            self.val_near_path_l1
        )
    }
}

/// What training reports as it goes.
pub enum Event<'a> {
    /// Epoch `epoch` (1-based) starts with `steps` steps.
    EpochStart {
        epoch: usize,
        steps: u64,
    },
    /// A step finished with these losses (path L1 in metres, collision BCE).
    Step {
        path_l1: f64,
        collision_bce: f64,
    },
    Validating,
    EpochEnd(&'a EpochMetrics),
}

/// Trains (or resumes) and returns the final description.
pub fn train(opts: &TrainOptions, progress: &mut dyn FnMut(Event)) -> Result<Description> {
    opts.model.validate()?;
    opts.train.validate()?;
    let camera = (opts.train.partial_clouds > 0.0).then_some(&opts.camera);
    if let Some(c) = camera {
        c.validate()?;
    }
    if opts.data.is_empty() {
        return Err(Error::Config("at least one dataset is needed".into()));
    }
    if opts.devices.is_empty() || opts.devices.len() > opts.train.clouds_per_step {
        return Err(Error::Config(format!(
            "{} devices given; between 1 and train.clouds_per_step ({}) are needed, as each \
             device encodes at least one cloud per step",
            opts.devices.len(),
            opts.train.clouds_per_step
        )));
    }
    let _lock = nmf_core::io::lock_dir(&opts.out)?;
    // Weights, moments and gradients that fall into the subnormal range would slow every
    // operation on them on Intel cores; they compute as zeros instead.
    let _flush = crate::flush::PoolFlushing::new();
    let started = Instant::now();
    let objects: Vec<ObjectData> = opts
        .data
        .iter()
        .map(|d| {
            data::load(
                d,
                opts.seed,
                opts.train.validation_fraction,
                opts.train.data_fraction,
            )
        })
        .collect::<Result<_>>()?;
    let cfg = &opts.model;
    let tc = &opts.train;

    let (mut desc, w, optimizer_state) = if opts.resume {
        resume_state(opts, &objects, camera)?
    } else {
        if opts.out.join(checkpoint::DESCRIPTION).exists() {
            return Err(Error::Config(format!(
                "{} already holds a model; pass --resume to continue it or choose another --out",
                opts.out.display()
            )));
        }
        let desc = Description {
            camera: camera.cloned(),
            ..Description::untrained(
                cfg.clone(),
                tc.clone(),
                opts.seed,
                Normalisation::fit(&objects),
                objects.iter().map(|o| o.source.clone()).collect(),
            )
        };
        (desc, weights::init(cfg, opts.seed), None)
    };
    // Training time of earlier sessions, for the seconds column.
    let earlier = desc.metrics.last().map_or(0.0, |m| m.seconds);

    let devices: Vec<Device> = opts
        .devices
        .iter()
        .map(|d| d.device().map(Device::autodiff))
        .collect::<Result<_>>()?;
    let mut model = Fields::from_weights(&w, cfg, &devices[0]);
    let mut optim = AdamConfig::new()
        .with_beta_1(tc.beta1 as f32)
        .with_beta_2(tc.beta2 as f32)
        .with_epsilon(tc.epsilon as f32)
        .with_weight_decay(Some(WeightDecayConfig::new(tc.weight_decay as f32)))
        .init();
    if let Some(bytes) = optimizer_state {
        let bytes =
            checkpoint::canonical_optimizer(bytes, cfg, &opts.out.join(checkpoint::OPTIMIZER))?;
        optim = optim
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
            .map_err(checkpoint::optimizer_error(
                &opts.out.join(checkpoint::OPTIMIZER),
            ))?;
    }

    let per_step = (tc.clouds_per_step * tc.poses_per_cloud) as u64;
    let total_train: usize = objects.iter().map(|o| o.path_train.len()).sum();
    let per_epoch = if tc.samples_per_epoch > 0 {
        tc.samples_per_epoch
    } else {
        total_train
    };
    let steps_per_epoch = (per_epoch as u64).div_ceil(per_step).max(1);
    let total_steps = steps_per_epoch * tc.epochs as u64;

    for epoch in desc.epochs..tc.epochs {
        progress(Event::EpochStart {
            epoch: epoch + 1,
            steps: steps_per_epoch,
        });
        let (mut sum_l1, mut sum_bce) = (0.0, 0.0);
        for _ in 0..steps_per_epoch {
            let step = desc.steps + 1;
            let batch = Batch::sample(&objects, &desc, opts.seed, step);
            let lr = tc.learning_rate_at(step, total_steps);
            let (next, l1, bce) = train_step(model, &mut optim, &batch, &desc, lr, &devices);
            model = next;
            let l1_m = l1 * desc.normalisation.path_length_scale as f64;
            if !l1.is_finite() || !bce.is_finite() {
                let kept = if desc.epochs > 0 {
                    format!(
                        "the last good checkpoint (epoch {}) is in {}",
                        desc.epochs,
                        opts.out.display()
                    )
                } else {
                    "no checkpoint was written".to_string()
                };
                return Err(Error::Diverged(format!(
                    "training diverged at epoch {} step {step}: path L1 {l1_m}, collision BCE \
                     {bce}; {kept} (try a lower train.learning_rate)",
                    epoch + 1,
                )));
            }
            sum_l1 += l1_m;
            sum_bce += bce;
            desc.steps = step;
            progress(Event::Step {
                path_l1: l1_m,
                collision_bce: bce,
            });
        }
        progress(Event::Validating);
        let w = model.to_weights();
        weights::check(&w, cfg).map_err(|e| {
            Error::Diverged(format!("training diverged in epoch {}: {e}", epoch + 1))
        })?;
        let mut m = validate(&desc, &w, &objects, opts.seed)?;
        m.epoch = epoch + 1;
        m.steps = desc.steps;
        m.samples = desc.steps * per_step;
        m.seconds = earlier + started.elapsed().as_secs_f64();
        m.train_path_l1 = sum_l1 / steps_per_epoch as f64;
        m.train_collision_bce = sum_bce / steps_per_epoch as f64;
        desc.metrics.push(m);
        desc.epochs = epoch + 1;
        let state = optim.into_bytes().map_err(checkpoint::optimizer_error(
            &opts.out.join(checkpoint::OPTIMIZER),
        ))?;
        let state = checkpoint::canonical_optimizer(
            state.to_vec(),
            cfg,
            &opts.out.join(checkpoint::OPTIMIZER),
        )?;
        checkpoint::save(&opts.out, &mut desc, &w, Some(&state[..]))?;
        write_csv(&opts.out, &desc.metrics)?;
        progress(Event::EpochEnd(desc.metrics.last().expect("pushed")));
    }
    Ok(desc)
}

type Resumed = (Description, weights::Weights, Option<Vec<u8>>);

fn resume_state(
    opts: &TrainOptions,
    objects: &[ObjectData],
    camera: Option<&nmf_core::camera::Camera>,
) -> Result<Resumed> {
    let (desc, w) = checkpoint::load(&opts.out)?;
    let differs = |what: &str| {
        Err(Error::Config(format!(
            "{}: cannot resume with another {what} than the checkpoint's",
            opts.out.display()
        )))
    };
    if desc.model != opts.model {
        return differs("architecture ([model])");
    }
    let same_recipe = TrainConfig {
        epochs: desc.train.epochs,
        ..opts.train.clone()
    };
    if desc.train != same_recipe {
        return differs("training recipe ([train], apart from epochs)");
    }
    if desc.camera.as_ref() != camera {
        return differs("camera ([camera], with train.partial_clouds)");
    }
    if desc.seed != opts.seed {
        return differs("seed");
    }
    let shas: Vec<_> = objects.iter().map(|o| &o.source.manifest_sha256).collect();
    if desc
        .datasets
        .iter()
        .map(|d| &d.manifest_sha256)
        .collect::<Vec<_>>()
        != shas
    {
        return differs("dataset");
    }
    let state = checkpoint::load_optimizer(&opts.out, &desc)?;
    let mut desc = desc;
    desc.train.epochs = opts.train.epochs;
    Ok((desc, w, Some(state)))
}

fn write_csv(dir: &Path, metrics: &[EpochMetrics]) -> Result<()> {
    let mut text = String::from(CSV_HEADER);
    text.push('\n');
    for m in metrics {
        text.push_str(&m.csv());
        text.push('\n');
    }
    let path = dir.join("metrics.csv");
    nmf_core::io::write_atomically(&path, |w| w.write_all(text.as_bytes())).map_err(Error::from)
}

/// One step's inputs.
struct Batch {
    clouds: Vec<Vec<[f32; 3]>>,
    cloud_of: Vec<i32>,
    path_x: Vec<f32>,
    path_y: Vec<f32>,
    collision_x: Vec<f32>,
    collision_y: Vec<f32>,
}

impl Batch {
    fn sample(objects: &[ObjectData], desc: &Description, seed: u64, step: u64) -> Batch {
        let (cfg, tc, norm) = (&desc.model, &desc.train, &desc.normalisation);
        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ mix(step)));
        let p = tc.poses_per_cloud;
        let mut b = Batch {
            clouds: Vec::new(),
            cloud_of: Vec::new(),
            path_x: Vec::new(),
            path_y: Vec::new(),
            collision_x: Vec::new(),
            collision_y: Vec::new(),
        };
        for c in 0..tc.clouds_per_step {
            let o = &objects[rng.random_range(0..objects.len())];
            let cloud_seed = rng.next_u64();
            let view = desc
                .camera
                .as_ref()
                .filter(|_| rng.random::<f64>() < tc.partial_clouds)
                .and_then(|camera| data::random_view_cloud(o, camera, cfg.points, cloud_seed));
            b.clouds
                .push(view.unwrap_or_else(|| data::cloud(&o.object, cfg.points, cloud_seed)));
            let mut take = |s: &Samples, x: &mut Vec<f32>, y: &mut Vec<f32>, scale: f32| {
                for _ in 0..p {
                    let i = rng.random_range(0..s.len());
                    x.extend(norm.input(&s.poses[i]));
                    y.push(s.labels[i] / scale);
                }
            };
            take(
                &o.path_train,
                &mut b.path_x,
                &mut b.path_y,
                norm.path_length_scale,
            );
            take(
                &o.collision_train,
                &mut b.collision_x,
                &mut b.collision_y,
                1.0,
            );
            b.cloud_of.extend(std::iter::repeat_n(c as i32, p));
        }
        b
    }
}

/// log(1 + eˣ), stable for large |z|.
fn softplus(z: Tensor<1>) -> Tensor<1> {
    relu(z.clone()) + z.abs().neg().exp().log1p()
}

/// Binary cross-entropy on logits: softplus(z) − y·z.
fn bce_with_logits(z: Tensor<1>, y: Tensor<1>) -> Tensor<1> {
    (softplus(z.clone()) - y * z).mean()
}

fn train_step(
    model: Fields,
    optim: &mut burn::optim::ModuleOptimizer,
    b: &Batch,
    desc: &Description,
    learning_rate: f64,
    devices: &[Device],
) -> (Fields, f64, f64) {
    let c = b.clouds.len();
    let mut grads = Vec::with_capacity(devices.len());
    let (mut l1_sum, mut bce_sum) = (0.0, 0.0);
    for (i, device) in devices.iter().enumerate() {
        // Device i takes clouds lo..hi and their poses.
        let (lo, hi) = (i * c / devices.len(), (i + 1) * c / devices.len());
        let replica = if i == 0 {
            model.clone()
        } else {
            model.clone().fork(device)
        };
        // On the CPU the heads run their own pass (`backprop`), the encoders burn's.
        let heads = if crate::device::on_cpu(device) {
            HeadsBackward::Own
        } else {
            HeadsBackward::Autodiff
        };
        let (g, l1, bce) = shard_gradients(&replica, b, desc, device, lo..hi, heads);
        l1_sum += l1;
        bce_sum += bce;
        grads.push((g, device.clone()));
    }
    let model = optim.step_multi(learning_rate, model, MultiGradientsParams { grads });
    (model, l1_sum, bce_sum)
}

/// How the heads' gradients are formed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum HeadsBackward {
    /// burn's autodiff, as the encoders'.
    Autodiff,
    /// [`HeadPass`], the encoders' gradients from their features' (CPU only).
    Own,
}

/// The gradients of the step's loss on clouds `shard` of `b` and their poses, on
/// `device`, scaled by the shard's share of the batch; and the shard's part of the
/// batch's path L1 and collision BCE.
fn shard_gradients(
    replica: &Fields,
    b: &Batch,
    desc: &Description,
    device: &Device,
    shard: Range<usize>,
    heads: HeadsBackward,
) -> (GradientsParams, f64, f64) {
    let (cfg, tc) = (&desc.model, &desc.train);
    let path_length_scale = desc.normalisation.path_length_scale as f64;
    let (c, p) = (b.clouds.len(), tc.poses_per_cloud);
    let (lo, hi) = (shard.start, shard.end);
    let m = (hi - lo) * p;
    let clouds: Vec<&[[f32; 3]]> = b.clouds[lo..hi].iter().map(|c| c.as_slice()).collect();
    let clouds = cloud_tensor(&clouds, device);
    let rows = lo * p..hi * p;
    // The shard's poses, 9 numbers each.
    let poses = rows.start * 9..rows.end * 9;
    let t1 =
        |y: &[f32]| Tensor::<1>::from_data(TensorData::new(y[rows.clone()].to_vec(), [m]), device);
    let fv = replica.path_length.encoder.forward(clouds.clone(), cfg);
    let fc = replica.collision.encoder.forward(clouds, cfg);
    let passes = (heads == HeadsBackward::Own).then(|| {
        let pass = |head: &Head, f: &Tensor<2>, x: &[f32]| {
            let x = x[poses.clone()].as_chunks::<9>().0.to_vec();
            HeadPass::forward(head, &host(f.clone()), x, p)
        };
        (
            pass(&replica.path_length.head, &fv, &b.path_x),
            pass(&replica.collision.head, &fc, &b.collision_x),
        )
    });
    let (zv, zc) = match &passes {
        Some((pv, pc)) => {
            let leaf = |pass: &HeadPass| {
                Tensor::<1>::from_data(TensorData::new(pass.outputs().to_vec(), [m]), device)
                    .require_grad()
            };
            (leaf(pv), leaf(pc))
        }
        None => {
            let cloud_of: Vec<i32> = b.cloud_of[rows.clone()]
                .iter()
                .map(|&k| k - lo as i32)
                .collect();
            let cloud_of = Tensor::<1, Int>::from_data(TensorData::new(cloud_of, [m]), device);
            let x = |x: &[f32]| {
                Tensor::<2>::from_data(TensorData::new(x[poses.clone()].to_vec(), [m, 9]), device)
            };
            (
                replica
                    .path_length
                    .head
                    .forward(fv.clone(), cloud_of.clone(), x(&b.path_x)),
                replica
                    .collision
                    .head
                    .forward(fc.clone(), cloud_of, x(&b.collision_x)),
            )
        }
    };
    let pred = match cfg.path_output {
        crate::config::PathOutput::Softplus => softplus(zv.clone()),
        crate::config::PathOutput::Linear => zv.clone(),
    };
    let y = t1(&b.path_y);
    let error = (pred - y.clone()).abs();
    let l1 = error.clone().mean();
    let path_loss = if tc.near_goal_weight > 0.0 {
        // Labels are in units of the normalisation scale.
        let scale = tc.near_goal_scale / path_length_scale;
        let w = y
            .div_scalar(-scale)
            .exp()
            .mul_scalar(tc.near_goal_weight)
            .add_scalar(1.0);
        (error * w.clone()).sum() / w.sum()
    } else {
        l1.clone()
    };
    let bce = bce_with_logits(zc.clone(), t1(&b.collision_y));
    let values = host(Tensor::cat(vec![l1.clone(), bce.clone()], 0));
    // Shards' means weighted by their share add up to the whole batch's mean.
    let share = (hi - lo) as f64 / c as f64;
    let loss = (path_loss + bce).mul_scalar(share);
    let g = match passes {
        None => GradientsParams::from_grads(loss.backward(), replica),
        Some((pv, pc)) => {
            // The loss's gradient with respect to the heads' outputs, then the heads'
            // backward pass, then the encoders' from the features' gradients.
            let lg = loss.backward();
            let dz = |z: &Tensor<1>| host(z.grad(&lg).expect("the outputs are leaves"));
            let (gv, gc) = (pv.backward(&dz(&zv)), pc.backward(&dz(&zc)));
            let feature = |g: &HeadGradients| {
                let shape = [hi - lo, cfg.feature];
                Tensor::<2>::from_data(TensorData::new(g.features.clone(), shape), device)
            };
            let features = (fv * feature(&gv)).sum() + (fc * feature(&gc)).sum();
            let mut grads = GradientsParams::from_grads(features.backward(), replica);
            let inner = device.clone().inner();
            gv.register(&replica.path_length.head, &mut grads, &inner);
            gc.register(&replica.collision.head, &mut grads, &inner);
            grads
        }
    };
    (g, values[0] as f64 * share, values[1] as f64 * share)
}

/// Validation figures of weights `w` on every object's held-out samples, each object's
/// cloud a fixed sample.
fn validate(
    desc: &Description,
    w: &weights::Weights,
    objects: &[ObjectData],
    seed: u64,
) -> Result<EpochMetrics> {
    let vf = ValueField::new(desc.clone(), w.clone());
    let max = desc.train.validation_max;
    let mean = desc.normalisation.path_length_scale;
    let (mut errors, mut baseline) = (Vec::new(), 0f64);
    let (mut near, mut near_n) = (0f64, 0usize);
    let (mut probs, mut labels, mut bce) = (Vec::new(), Vec::new(), 0f64);
    for (i, o) in objects.iter().enumerate() {
        let emb = vf.embed_object(&o.object, mix(seed ^ 0x7a11d ^ mix(i as u64)))?;
        let share = (max / objects.len()).max(1);
        let pv = subsample(&o.path_val, share);
        for (pred, label) in emb.query(&pv.poses).iter().zip(&pv.labels) {
            let e = (pred.path_length - label).abs();
            errors.push(e);
            baseline += (mean - label).abs() as f64;
            if *label < NEAR_GOAL {
                near += e as f64;
                near_n += 1;
            }
        }
        let cv = subsample(&o.collision_val, share);
        for (pred, &label) in emb.query(&cv.poses).iter().zip(&cv.labels) {
            let p = pred.collision.clamp(1e-7, 1.0 - 1e-7) as f64;
            bce -= if label >= 0.5 { p.ln() } else { (1.0 - p).ln() };
            probs.push(pred.collision);
            labels.push(label);
        }
    }
    let n = errors.len().max(1) as f64;
    let l1 = errors.iter().map(|&e| e as f64).sum::<f64>() / n;
    let c = classification(&probs, &labels, 0.5);
    Ok(EpochMetrics {
        epoch: 0,
        steps: 0,
        samples: 0,
        seconds: 0.0,
        train_path_l1: 0.0,
        train_collision_bce: 0.0,
        val_path_l1: l1,
        val_path_l1_p50: quantile(&mut errors, 0.5),
        val_path_l1_p90: quantile(&mut errors, 0.9),
        val_path_l1_p99: quantile(&mut errors, 0.99),
        val_mean_predictor_l1: baseline / n,
        val_near_path_l1: near / near_n.max(1) as f64,
        val_collision_bce: bce / labels.len().max(1) as f64,
        val_collision_accuracy: c.accuracy,
        val_collision_precision: c.precision,
        val_collision_recall: c.recall,
        val_collision_auroc: c.auroc,
    })
}

/// At most `max` samples, evenly strided (deterministic).
fn subsample(s: &Samples, max: usize) -> Samples {
    if s.len() <= max {
        return s.clone();
    }
    let mut out = Samples::default();
    for k in 0..max {
        let i = k * s.len() / max;
        out.poses.push(s.poses[i]);
        out.labels.push(s.labels[i]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PathOutput;
    use burn::module::ParamId;

    fn uniform(rng: &mut ChaCha8Rng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(lo..hi)).collect()
    }

    /// Every parameter's gradient of one step's loss, by both ways of forming the heads'.
    #[test]
    fn the_heads_own_backward_pass_gives_the_gradients_of_burns_autodiff() {
        for (output, near_goal_weight) in [(PathOutput::Linear, 0.0), (PathOutput::Softplus, 3.0)] {
            // 40 wide (not whole 16-wide panels), and 300 poses a cloud (two chunks, one
            // partial): the padded paths run.
            let cfg = ModelConfig {
                points: 64,
                k: 8,
                edge_channels: vec![8, 16],
                feature: 24,
                layers: 4,
                hidden: 40,
                path_output: output,
                ..ModelConfig::default()
            };
            let tc = TrainConfig {
                clouds_per_step: 2,
                poses_per_cloud: 300,
                near_goal_weight,
                ..TrainConfig::default()
            };
            let normalisation = Normalisation {
                translation_mean: [0.0; 3],
                translation_std: [1.0; 3],
                path_length_scale: 0.3,
                translation_range: None,
            };
            let desc =
                Description::untrained(cfg.clone(), tc.clone(), 0, normalisation, Vec::new());
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let m = 2 * tc.poses_per_cloud;
            let b = Batch {
                clouds: (0..2)
                    .map(|_| {
                        uniform(&mut rng, 3 * cfg.points, -0.05, 0.05)
                            .chunks(3)
                            .map(|p| [p[0], p[1], p[2]])
                            .collect()
                    })
                    .collect(),
                cloud_of: (0..m as i32)
                    .map(|i| i / tc.poses_per_cloud as i32)
                    .collect(),
                path_x: uniform(&mut rng, 9 * m, -1.5, 1.5),
                path_y: uniform(&mut rng, m, 0.0, 3.0),
                collision_x: uniform(&mut rng, 9 * m, -1.5, 1.5),
                collision_y: (0..m).map(|_| rng.random_range(0..2) as f32).collect(),
            };
            let device = Device::flex().autodiff();
            let model = Fields::from_weights(&weights::init(&cfg, 7), &cfg, &device);
            let run = |heads| shard_gradients(&model, &b, &desc, &device, 0..2, heads);
            let (burn, l1_burn, bce_burn) = run(HeadsBackward::Autodiff);
            let (own, l1_own, bce_own) = run(HeadsBackward::Own);
            assert!((l1_burn - l1_own).abs() < 1e-5 && (bce_burn - bce_own).abs() < 1e-5);
            for (i, (name, shape)) in weights::layout(&cfg).into_iter().enumerate() {
                let id = ParamId::from(i as u64 + 1);
                let values = |g: &GradientsParams| match shape.len() {
                    2 => host(g.get::<2>(id).expect("a gradient for each weight")),
                    _ => host(g.get::<1>(id).expect("a gradient for each bias")),
                };
                let (a, o) = (values(&burn), values(&own));
                let largest = a.iter().fold(0f32, |m, v| m.max(v.abs()));
                let worst = a
                    .iter()
                    .zip(&o)
                    .fold(0f32, |m, (a, o)| m.max((a - o).abs()));
                assert!(largest > 0.0, "{name}: no gradient");
                assert!(
                    worst <= 1e-4 * largest,
                    "{name} ({output:?}): the gradients differ by {worst}, the largest is {largest}"
                );
            }
        }
    }
}

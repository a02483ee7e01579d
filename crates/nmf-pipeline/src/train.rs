//! The training stage, and queries of a trained model's fields.

use std::path::PathBuf;

use nmf_model::train::Event;
use nmf_model::{Description, TrainOptions, ValueField};

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Context, Error, Result, invalid};

/// What `train` trains; `None` takes the configuration's value.
#[derive(Clone, Debug)]
pub struct TrainRequest {
    /// Dataset directories (several: one model over several objects), or directories of
    /// them ([`datasets_in`]).
    pub data: Vec<PathBuf>,
    /// Model directory: weights, description, optimiser state and metrics.csv, written
    /// after every epoch.
    pub out: PathBuf,
    /// Epochs (`train.epochs`); with `resume`, the total to reach.
    pub epochs: Option<usize>,
    /// Continue the training in `out` from its last checkpoint.
    pub resume: bool,
    /// burn backends: "cpu", "cuda[:N]" (feature `cuda`) or "wgpu" (feature `wgpu`);
    /// several train on several devices. Empty: the CPU.
    pub devices: Vec<String>,
    /// Random seed (`seed`).
    pub seed: Option<u64>,
}

/// Poses to ask a model about, in the object frame.
#[derive(Clone, Debug)]
pub struct QueryRequest {
    /// Model directory written by [`train`].
    pub model: PathBuf,
    /// The object whose cloud is encoded (default: the model's first dataset's object).
    pub object: Option<ObjectRef>,
    pub poses: Vec<nmf_core::Pose>,
    /// Seed of the cloud's surface sample (`seed`).
    pub seed: Option<u64>,
}

/// The fields' answers, one per pose in the request's order.
#[derive(Clone, Debug)]
pub struct QueryResult {
    pub object: ObjectRef,
    pub answers: Vec<nmf_model::Answer>,
}

/// The datasets `dirs` name: each a dataset directory, or a directory of datasets (what
/// `nmf generate` writes for a directory of meshes), expanded in name order.
pub fn datasets_in(dirs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for dir in dirs {
        if dir.join("manifest.json").exists() || !dir.is_dir() {
            // A dataset, or not a directory at all (the reader says what is wrong).
            out.push(dir.clone());
            continue;
        }
        let mut inner: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("manifest.json").exists())
            .collect();
        inner.sort();
        if inner.is_empty() {
            out.push(dir.clone());
        }
        out.extend(inner);
    }
    Ok(out)
}

/// Trains the path-length and collision fields on datasets, with a checkpoint after
/// every epoch (progress and each epoch's metrics on stderr).
pub fn train(config: &Config, args: &TrainRequest) -> Result<Description> {
    config.validate()?;
    let mut recipe = config.train.clone();
    if let Some(e) = args.epochs {
        recipe.epochs = e;
    }
    let opts = TrainOptions {
        data: datasets_in(&args.data)?,
        out: args.out.clone(),
        model: config.model.clone(),
        train: recipe,
        seed: args.seed.unwrap_or(config.seed),
        camera: config.camera.clone(),
        devices: if args.devices.is_empty() {
            vec![nmf_model::device::DeviceKind::Cpu]
        } else {
            args.devices
                .iter()
                .map(|d| d.parse())
                .collect::<Result<_, nmf_model::Error>>()?
        },
        resume: args.resume,
    };
    let mut bar: Option<indicatif::ProgressBar> = None;
    let (mut sum, mut n, mut current) = (0.0, 0u64, 0usize);
    let desc = nmf_model::train(&opts, &mut |event| match event {
        Event::EpochStart { epoch, steps } => {
            let b = indicatif::ProgressBar::new(steps).with_style(
                indicatif::ProgressStyle::with_template(
                    "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} steps (ETA {eta})",
                )
                .expect("valid template"),
            );
            b.set_message(format!("epoch {epoch}/{}", opts.train.epochs));
            bar = Some(b);
            (sum, n, current) = (0.0, 0, epoch);
        }
        Event::Step { path_l1, .. } => {
            if let Some(b) = &bar {
                sum += path_l1;
                n += 1;
                b.set_message(format!(
                    "epoch {}: path L1 {:.4} m",
                    b.message()
                        .split(':')
                        .next()
                        .unwrap_or("")
                        .trim_start_matches("epoch "),
                    sum / n as f64
                ));
                b.inc(1);
            }
        }
        Event::Validating => {
            if let Some(b) = &bar {
                b.set_message(format!("{} (validating)", b.message()));
            }
        }
        Event::EpochEnd(m) => {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
            eprintln!(
                "epoch {}: train L1 {:.4} m, BCE {:.4} | val L1 {:.4} m (p50 {:.4}, p90 {:.4}; within 2 cm of a grasp {:.4}; mean predictor {:.4}), BCE {:.4}, acc {:.3}, prec {:.3}, rec {:.3}, AUROC {:.4} | {:.0} s",
                m.epoch,
                m.train_path_l1,
                m.train_collision_bce,
                m.val_path_l1,
                m.val_path_l1_p50,
                m.val_path_l1_p90,
                m.val_near_path_l1,
                m.val_mean_predictor_l1,
                m.val_collision_bce,
                m.val_collision_accuracy,
                m.val_collision_precision,
                m.val_collision_recall,
                m.val_collision_auroc,
                m.seconds
            );
        }
    })?;
    Ok(desc)
}

/// The path length and collision probability the model predicts at each pose; a pose
/// outside the region it was trained on is said so in its answer and in a warning.
pub fn query(config: &Config, args: &QueryRequest) -> Result<QueryResult> {
    let field = ValueField::load(&args.model)?;
    let name = ObjectRef::or_trained(args.object.as_ref(), &field);
    let object = nmf_core::Object::resolve(&name.name, name.scale)?;
    let poses = &args.poses;
    if poses.is_empty() {
        invalid!("no pose to query");
    }
    let embedded = field.embed_object(&object, args.seed.unwrap_or(config.seed))?;
    let answers =
        nmf_model::answer(&embedded, &field.description.normalisation, poses).context("--pose")?;
    let outside = answers.iter().filter(|a| !a.in_training_region).count();
    if outside > 0 {
        log::warn!(
            "{outside} of {} poses lie outside the region the model was trained on; its answers there are extrapolation",
            poses.len()
        );
    }
    Ok(QueryResult {
        object: name,
        answers,
    })
}

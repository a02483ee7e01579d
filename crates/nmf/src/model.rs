//! `nmf train` and `nmf query`: the learned fields.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use nmf_core::se3::{pose_from_parts, serialize_pose};
use nmf_model::train::Event;
use nmf_model::{TrainOptions, ValueField, train};
use serde_json::json;

use crate::Output;
use crate::config::Config;

#[derive(Args)]
pub struct TrainArgs {
    /// Dataset directory made by `nmf generate`; repeat it to train one model on several
    /// objects.
    #[arg(long, value_name = "DIR", required = true)]
    data: Vec<PathBuf>,
    /// Model directory: weights, description, optimiser state and metrics.csv, written
    /// after every epoch.
    #[arg(long, value_name = "MODEL_DIR")]
    out: PathBuf,
    /// Epochs (default: the config's train.epochs); with --resume, the total to reach.
    #[arg(long)]
    epochs: Option<usize>,
    /// Continue the training in MODEL_DIR from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// burn backend: cpu, cuda[:N] (feature `cuda`) or wgpu (feature `wgpu`); a comma
    /// list (cuda:0,cuda:1) trains on several devices.
    #[arg(long, default_value = "cpu", value_delimiter = ',')]
    device: Vec<String>,
    /// Random seed (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
}

#[derive(Args)]
pub struct QueryArgs {
    /// Model directory written by `nmf train`.
    #[arg(long, value_name = "MODEL_DIR")]
    model: PathBuf,
    /// The object whose cloud is encoded: a built-in name or an OBJ/STL path (default:
    /// the model's first dataset's object).
    #[arg(long)]
    object: Option<String>,
    /// Scale of a mesh given with --object.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Gripper pose in the object frame: x,y,z,qw,qx,qy,qz; repeat for several.
    #[arg(
        long,
        required = true,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "X,Y,Z,QW,QX,QY,QZ",
        action = clap::ArgAction::Append
    )]
    pose: Vec<f64>,
    /// Seed of the cloud's surface sample (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
}

pub fn run_train(out: &Output, config: &Config, args: &TrainArgs) -> Result<()> {
    let mut recipe = config.train.clone();
    if let Some(e) = args.epochs {
        recipe.epochs = e;
    }
    let opts = TrainOptions {
        data: args.data.clone(),
        out: args.out.clone(),
        model: config.model.clone(),
        train: recipe,
        seed: args.seed.unwrap_or(config.seed),
        devices: args
            .device
            .iter()
            .map(|d| d.parse())
            .collect::<Result<_, _>>()?,
        resume: args.resume,
    };
    let mut bar: Option<indicatif::ProgressBar> = None;
    let (mut sum, mut n, mut current) = (0.0, 0u64, 0usize);
    let desc = train(&opts, &mut |event| match event {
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
    let last = desc.metrics.last();
    out.emit(
        &json!({ "model": args.out, "epochs": desc.epochs, "steps": desc.steps, "metrics": last }),
        || {
            format!(
                "model in {} ({} epochs, {} steps; metrics.csv there)",
                args.out.display(),
                desc.epochs,
                desc.steps
            )
        },
    )
}

/// The object a command works on: the one given (with its scale), else the model's first
/// dataset's.
pub(crate) fn object_of(field: &ValueField, object: Option<&str>, scale: f64) -> (String, f64) {
    match object {
        Some(o) => (o.to_string(), scale),
        None => field.training_object(),
    }
}

pub fn run_query(out: &Output, config: &Config, args: &QueryArgs) -> Result<()> {
    let field = ValueField::load(&args.model)?;
    let (name, scale) = object_of(&field, args.object.as_deref(), args.scale);
    let object = nmf_core::Object::resolve(&name, scale)?;
    if !args.pose.len().is_multiple_of(7) || args.pose.is_empty() {
        bail!("--pose needs 7 numbers x,y,z,qw,qx,qy,qz");
    }
    let poses = args
        .pose
        .chunks(7)
        .map(|p| pose_from_parts([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]))
        .collect::<Result<Vec<_>, _>>()?;
    let embedded = field.embed_object(&object, args.seed.unwrap_or(config.seed))?;
    let answers =
        nmf_model::answer(&embedded, &field.description.normalisation, &poses).context("--pose")?;
    let outside = answers.iter().filter(|a| !a.in_training_region).count();
    if outside > 0 {
        log::warn!(
            "{outside} of {} poses lie outside the region the model was trained on; its answers there are extrapolation",
            poses.len()
        );
    }
    let doc: Vec<_> = poses
        .iter()
        .zip(&answers)
        .map(|(p, a)| {
            json!({
                "pose": serialize_pose(p, serde_json::value::Serializer).unwrap_or_default(),
                "path_length": a.prediction.path_length,
                "collision_probability": a.prediction.collision,
                "in_training_region": a.in_training_region,
            })
        })
        .collect();
    out.emit(&json!({ "object": name, "predictions": doc }), || {
        answers
            .iter()
            .zip(args.pose.chunks(7))
            .map(|(a, p)| {
                let (r, inside) = (&a.prediction, a.in_training_region);
                format!(
                    "pose {p:?}: path length {:.4} m, collision probability {:.3}{}",
                    r.path_length,
                    r.collision,
                    if inside {
                        ""
                    } else {
                        " (outside the training region)"
                    }
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    })
}

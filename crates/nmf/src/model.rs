//! `nmf train` and `nmf query`: the learned fields.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use nmf_core::se3::{pose_from_parts, serialize_pose};
use nmf_pipeline::train::{QueryRequest, TrainRequest, query, train};
use nmf_pipeline::{Config, ObjectRef};
use serde_json::json;

use crate::Output;

#[derive(Args)]
pub struct TrainArgs {
    /// Dataset directory made by `nmf generate`, or a directory of them (`nmf generate`
    /// of a directory of meshes); repeat it to train one model on several objects (each
    /// step draws its [train] clouds_per_step clouds from objects at random).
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
    /// The object whose cloud is encoded: a built-in name or an OBJ/STL/DAE path (default:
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
    let request = TrainRequest {
        data: args.data.clone(),
        out: args.out.clone(),
        epochs: args.epochs,
        resume: args.resume,
        devices: args.device.clone(),
        seed: args.seed,
    };
    let desc = train(config, &request)?;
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

pub fn run_query(out: &Output, config: &Config, args: &QueryArgs) -> Result<()> {
    if !args.pose.len().is_multiple_of(7) || args.pose.is_empty() {
        bail!("--pose needs 7 numbers x,y,z,qw,qx,qy,qz");
    }
    let poses = args
        .pose
        .chunks(7)
        .map(|p| pose_from_parts([p[0], p[1], p[2]], [p[3], p[4], p[5], p[6]]))
        .collect::<Result<Vec<_>, _>>()?;
    let request = QueryRequest {
        model: args.model.clone(),
        object: args.object.as_ref().map(|o| ObjectRef::new(o, args.scale)),
        poses: poses.clone(),
        seed: args.seed,
    };
    let r = query(config, &request)?;
    let doc: Vec<_> = poses
        .iter()
        .zip(&r.answers)
        .map(|(p, a)| {
            json!({
                "pose": serialize_pose(p, serde_json::value::Serializer).unwrap_or_default(),
                "path_length": a.prediction.path_length,
                "collision_probability": a.prediction.collision,
                "in_training_region": a.in_training_region,
            })
        })
        .collect();
    out.emit(
        &json!({ "object": r.object.name, "predictions": doc }),
        || {
            r.answers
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
        },
    )
}

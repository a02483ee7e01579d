//! `nmf demo`: the whole pipeline on one object and its report.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use nmf_pipeline::Config;
use nmf_pipeline::demo::{DemoRequest, demo};

use crate::Output;

#[derive(Args)]
pub struct DemoArgs {
    /// Output directory (created; a demo there is continued).
    #[arg(long, value_name = "DIR", default_value = "nmf-demo")]
    out: PathBuf,
    /// The object: a built-in name or an OBJ/STL/DAE path.
    #[arg(long, default_value = "box_a")]
    object: String,
    /// Trajectories in the dataset.
    #[arg(long, default_value_t = DemoRequest::default().trajectories)]
    trajectories: u64,
    /// Training epochs (of the config's train.samples_per_epoch each).
    #[arg(long, default_value_t = DemoRequest::default().epochs)]
    epochs: usize,
    /// Reaching episodes per setting (static, moving) and controller (learned, oracle).
    #[arg(long, default_value_t = DemoRequest::default().episodes)]
    episodes: usize,
    /// Steps per reaching episode (at the config's mpc.dt).
    #[arg(long, default_value_t = DemoRequest::default().steps)]
    steps: usize,
    /// Grasp trials per grasp source (learned, oracle).
    #[arg(long, default_value_t = DemoRequest::default().trials)]
    trials: usize,
    /// Random seed of every stage (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
}

pub fn run(out: &Output, config: &Config, args: &DemoArgs) -> Result<()> {
    let request = DemoRequest {
        out: args.out.clone(),
        object: args.object.clone(),
        trajectories: args.trajectories,
        epochs: args.epochs,
        episodes: args.episodes,
        steps: args.steps,
        trials: args.trials,
        seed: args.seed,
    };
    let r = demo(config, &request)?;
    out.emit(&r, || {
        format!(
            "demo finished in {:.1} min; report: {} (and {})",
            r.seconds / 60.0,
            r.report.display(),
            r.html.display()
        )
    })
}

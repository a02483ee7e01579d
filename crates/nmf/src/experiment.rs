//! `nmf experiment`: the paper's ablations, each one command.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use nmf_pipeline::Config;
use nmf_pipeline::experiment::{Experiment, ExperimentRequest, experiment};
use serde_json::json;

use crate::Output;

#[derive(Clone, Copy, ValueEnum)]
enum ExperimentArg {
    /// Training-set fraction: experiment.fractions of the trajectories.
    Fraction,
    /// Anchor count: experiment.anchors anchor grasps (goal sets of twice as many).
    Anchors,
    /// The dataset's planner: experiment.planners.
    Planner,
}

#[derive(Args)]
pub struct ExperimentArgs {
    /// Which ablation ([experiment] in the configuration sizes it and lists the variants).
    #[arg(value_enum)]
    experiment: ExperimentArg,
    /// Output directory: results in DIR/EXPERIMENT/, runs in DIR/runs/ (shared by the
    /// experiments, so keep one DIR for all three).
    #[arg(long, value_name = "DIR", default_value = "nmf-experiments")]
    out: PathBuf,
    /// The object: a built-in name or an OBJ/STL/DAE path.
    #[arg(long, default_value = "box_a")]
    object: String,
    /// Random seed of every stage (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
}

pub fn run(out: &Output, config: &Config, args: &ExperimentArgs) -> Result<()> {
    let request = ExperimentRequest {
        experiment: match args.experiment {
            ExperimentArg::Fraction => Experiment::Fraction,
            ExperimentArg::Anchors => Experiment::Anchors,
            ExperimentArg::Planner => Experiment::Planner,
        },
        out: args.out.clone(),
        object: args.object.clone(),
        seed: args.seed,
    };
    let r = experiment(config, &request)?;
    out.emit(
        &json!({ "report": r.report, "table": r.table, "seconds": r.seconds }),
        || {
            format!(
                "{}experiment {} finished in {:.1} min; report: {} (table: {})",
                r.table_markdown,
                request.experiment.name(),
                r.seconds / 60.0,
                r.report.display(),
                r.table.display()
            )
        },
    )
}

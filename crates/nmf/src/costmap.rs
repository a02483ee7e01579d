//! `nmf costmap`: the learned path length over the table plane for one grasp's
//! orientation (paper Fig. 3).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use nmf_pipeline::costmap::{CostmapRequest, costmap};
use nmf_pipeline::{Config, ObjectRef};

use crate::Output;

#[derive(Args)]
pub struct CostmapArgs {
    /// Model directory written by `nmf train`.
    #[arg(long, value_name = "MODEL_DIR")]
    model: PathBuf,
    /// The object: a built-in name or an OBJ/STL/DAE path (default: the model's first
    /// dataset's object).
    #[arg(long)]
    object: Option<String>,
    /// Scale of a mesh given with --object.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// The grasp whose orientation and height the map keeps: an index into the object's
    /// grasp set in the config's stable pose, best score first (default: 0, the best).
    #[arg(long, default_value_t = 0)]
    grasp: usize,
    /// Half-width of the map around the object's centre (m).
    #[arg(long, default_value_t = 0.25)]
    extent: f64,
    /// Cells along each axis.
    #[arg(long, default_value_t = 100)]
    cells: usize,
    /// Seed of the cloud's surface sample and the grasp sampler (default: the config's
    /// seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output PNG.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

pub fn run(out: &Output, config: &Config, args: &CostmapArgs) -> Result<()> {
    let request = CostmapRequest {
        model: args.model.clone(),
        object: args.object.as_ref().map(|o| ObjectRef::new(o, args.scale)),
        grasp: args.grasp,
        extent: args.extent,
        cells: args.cells,
        seed: args.seed,
        out: args.out.clone(),
    };
    let r = costmap(config, &request)?;
    let n = args.cells;
    out.emit(&r, || {
        format!(
            "{}: cost map of grasp {} ({n} × {n} cells, ±{} m): path length {:.3} … {:.3} m, {:.4} m at the grasp; {} cells judged colliding\nwrote {}",
            r.object,
            r.grasp,
            r.extent,
            r.path_length_range[0],
            r.path_length_range[1],
            r.path_length_at_grasp,
            r.colliding_cells,
            r.out.display()
        )
    })
}

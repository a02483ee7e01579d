//! `nmf grasps`: grasps on an object, its stable poses, and the anchor goal set.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use nmf_pipeline::Config;
use nmf_pipeline::grasps::{GraspsRequest, grasps};

use crate::{ObjectArg, Output};

#[derive(Args)]
pub struct GraspsArgs {
    #[command(flatten)]
    object: ObjectArg,
    /// Stable pose the object rests in (index into the list, most likely first; default:
    /// the config's grasps.stable_pose).
    #[arg(long)]
    stable_pose: Option<usize>,
    /// Number of anchor grasps K (default: the config's grasps.anchors); 2K goals.
    #[arg(long)]
    anchors: Option<usize>,
    /// Random seed (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output JSON file.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Test every grasp in physics (the `[physics]` trial with the object on the table in
    /// the stable pose: the open hand straight in from the pre-grasp, `trial.pregrasp`
    /// back, at `physics.approach_speed`; close, lift, hold) and record each verdict as
    /// "physics", each trial in "physics_trials".
    #[arg(long)]
    physics: bool,
}

pub fn run(out: &Output, config: &Config, args: &GraspsArgs) -> Result<()> {
    let request = GraspsRequest {
        object: args.object.to_ref(),
        stable_pose: args.stable_pose,
        anchors: args.anchors,
        seed: args.seed,
        out: args.out.clone(),
        physics: args.physics,
    };
    let r = grasps(config, &request)?;
    let physics_line = r.physics_outcomes.as_ref().map_or(String::new(), |o| {
        let parts: Vec<String> = o.iter().map(|(k, v)| format!("{v} {k}")).collect();
        format!(
            "; in physics (straight in from {} m back, closed, lifted, held) {} of {} hold the object ({})",
            r.pregrasp,
            r.physics_held.unwrap_or(0),
            r.grasps,
            parts.join(", ")
        )
    });
    let holding = match (r.anchors_hold, r.anchors_robust) {
        (false, _) => String::new(),
        (true, 0) => ", holding in physics".to_string(),
        (true, n) => format!(", holding in physics, also at {n} perturbations"),
    };
    out.emit(&r, || {
        format!(
            "{}: {} valid grasps in stable pose {} (p = {:.2}) of {}, {} goals ({} anchors + flips, each free and reachable{holding}){physics_line} in {:.2} s\nwrote {}",
            r.object,
            r.grasps,
            r.stable_pose,
            r.stable_pose_probability,
            r.stable_poses,
            r.goals,
            r.anchors,
            r.seconds,
            r.out.display()
        )
    })
}

//! `nmf generate` and `nmf dataset …`: trajectory datasets.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use nmf_data::{Shard, inspect};
use nmf_pipeline::Config;
use nmf_pipeline::generate::{GenerateRequest, generate, generate_each, merge, record};
use serde_json::json;

use crate::{ObjectArg, Output};

#[derive(Args)]
pub struct GenerateArgs {
    #[command(flatten)]
    object: ObjectArg,
    /// Trajectory slots (default: the config's dataset.trajectories).
    #[arg(long)]
    trajectories: Option<u64>,
    /// Output directory (created; a finished dataset there is never overwritten).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Planner (default: the config's [planner]). `rrt` is the paper's setting: plain RRT
    /// with goal bias and no shortcutting; `rrt-connect` is RRT-Connect with the
    /// configured shortcutting.
    #[arg(long, value_enum)]
    planner: Option<PlannerArg>,
    /// Make shard I of N (0-based) of the same dataset; `nmf dataset merge DIR` joins
    /// the shards' manifests once all are done.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Continue an interrupted run in DIR (same command and configuration).
    #[arg(long)]
    resume: bool,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Random seed (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
}

#[derive(Clone, Copy, ValueEnum)]
enum PlannerArg {
    Rrt,
    RrtConnect,
}

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Counts, a path-length histogram, and a checksum check of every file.
    Info {
        dir: PathBuf,
        /// Histogram bins over 0 ..= phi.
        #[arg(long, default_value_t = 10)]
        bins: usize,
    },
    /// Join the manifests of all shards in DIR into manifest.json, with the roadmap
    /// labels over all their trajectories.
    Merge { dir: PathBuf },
    /// Write a Rerun recording (.rrd) of the object and the first trajectories, each TCP
    /// path coloured by its path-length labels (needs a build with `--features rerun`).
    Record {
        dir: PathBuf,
        /// How many trajectories (the first ones of the first file).
        #[arg(long, default_value_t = 200)]
        trajectories: usize,
        /// Output .rrd file.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
}

pub fn run_generate(out: &Output, config: &Config, args: &GenerateArgs) -> Result<()> {
    let request = GenerateRequest {
        object: args.object.to_ref(),
        trajectories: args.trajectories,
        out: args.out.clone(),
        planner: args.planner.map(|p| match p {
            PlannerArg::Rrt => nmf_plan::PlannerKind::Rrt,
            PlannerArg::RrtConnect => nmf_plan::PlannerKind::RrtConnect,
        }),
        shard: match &args.shard {
            Some(s) => Shard::parse(s)?,
            None => Shard::WHOLE,
        },
        resume: args.resume,
        threads: args.threads,
        seed: args.seed,
    };
    if std::path::Path::new(&request.object.name).is_dir() {
        let members = generate_each(config, &request, &mut |i, n, mesh| {
            eprintln!("[{}/{n}] {}", i + 1, mesh.display());
        })?;
        let made = members.iter().filter(|m| m.generated.is_some()).count();
        let accepted: u64 = members
            .iter()
            .filter_map(|m| m.generated.as_ref())
            .map(|g| g.manifest.counts.accepted)
            .sum();
        let seconds: f64 = members
            .iter()
            .filter_map(|m| m.generated.as_ref())
            .map(|g| g.seconds)
            .sum();
        let doc = json!({
            "out": args.out.display().to_string(),
            "objects": members.len(),
            "generated": made,
            "kept": members.len() - made,
            "accepted": accepted,
            "seconds": seconds,
            "members": members.iter().map(|m| json!({
                "object": m.object,
                "out": m.out,
                "accepted": m.generated.as_ref().map(|g| g.manifest.counts.accepted),
                "seconds": m.generated.as_ref().map(|g| g.seconds),
            })).collect::<Vec<_>>(),
        });
        return out.emit(&doc, || {
            format!(
                "{} objects: {made} datasets generated ({accepted} accepted trajectories in \
                 {seconds:.0} s), {} finished ones kept, in {}/<object>/; train on them all \
                 with --data {}",
                members.len(),
                members.len() - made,
                args.out.display(),
                args.out.display()
            )
        });
    }
    let r = generate(config, &request)?;
    let (manifest, seconds) = (&r.manifest, r.seconds);
    let c = &manifest.counts;
    let doc = json!({
        "out": args.out.display().to_string(),
        "shard": manifest.shard,
        "counts": c,
        "files": manifest.files.len(),
        "seconds": seconds,
        "accepted_per_second": c.accepted as f64 / seconds,
    });
    out.emit(&doc, || {
        format!(
            "{}: {} of {} slots accepted ({} attempts: {} without a start, {} unplanned, {} IK failures, {} IK jumps, {} collisions at waypoints, {} between them, {} longer than phi), {} waypoints, {} collision labels ({} colliding); {} of {} goals end a trajectory (the fewest {}, the most {}); {} near-goal trajectories ({} waypoints, {} given up)\n{:.1} s, {:.0} accepted trajectories/s; wrote {} files and the manifest to {}",
            manifest.spec.object,
            c.accepted,
            c.slots,
            c.attempts,
            c.no_start,
            c.plan_failed,
            c.ik_failed,
            c.ik_jump,
            c.collision,
            c.motion_collision,
            c.dropped_too_long,
            c.waypoints,
            c.collision_samples,
            c.collision_positive,
            c.per_goal.iter().filter(|&&n| n > 0).count(),
            manifest.goals.len(),
            c.per_goal.iter().min().copied().unwrap_or(0),
            c.per_goal.iter().max().copied().unwrap_or(0),
            c.near_goal,
            c.near_goal_waypoints,
            c.near_goal_failed,
            seconds,
            c.accepted as f64 / seconds,
            manifest.files.len(),
            args.out.display()
        )
    })
}

/// Returns the exit status: 1 when `info` finds corrupted files.
pub fn run_dataset(out: &Output, command: &DatasetCommand) -> Result<u8> {
    match command {
        DatasetCommand::Info { dir, bins } => {
            if !(1..=1_000_000).contains(bins) {
                bail!("--bins = {bins} is out of range 1 ..= 1000000");
            }
            let info = inspect(dir, *bins)?;
            out.emit(&info, || {
                let c = &info.counts;
                let mut s = format!(
                    "{}: {} trajectories ({} slots, {} attempts) and {} near-goal ones, {} waypoint rows, {} collision rows ({} colliding), {} files\n",
                    info.object, c.accepted, c.slots, c.attempts, c.near_goal, info.trajectory_rows, info.collision_rows, c.collision_positive, info.files
                );
                s += "path length (m)   waypoints\n";
                let most = info.histogram.iter().copied().max().unwrap_or(1).max(1);
                for (i, n) in info.histogram.iter().enumerate() {
                    let bar = "#".repeat((40 * n / most) as usize);
                    s += &format!("{:.2} - {:.2}   {n:>9} {bar}\n", info.histogram_edges[i], info.histogram_edges[i + 1]);
                }
                if info.corrupted.is_empty() {
                    s += "all checksums match";
                } else {
                    s += &format!("CORRUPTED (checksum or row count differs, or missing): {}", info.corrupted.join(", "));
                }
                s
            })?;
            if info.corrupted.is_empty() {
                Ok(0)
            } else {
                eprintln!(
                    "error: {}: {} corrupted files",
                    dir.display(),
                    info.corrupted.len()
                );
                Ok(1)
            }
        }
        DatasetCommand::Record {
            dir,
            trajectories,
            out: path,
        } => {
            let n = record(dir, *trajectories, path)?;
            out.emit(&json!({ "out": path, "trajectories": n }), || {
                format!("wrote {n} trajectories to {}", path.display())
            })?;
            Ok(0)
        }
        DatasetCommand::Merge { dir } => {
            let m = merge(dir)?;
            out.emit(&json!({ "manifest": dir.join("manifest.json").display().to_string(), "counts": m.counts, "files": m.files.len() }), || {
                format!("merged {} files into {}", m.files.len(), dir.join("manifest.json").display())
            })?;
            Ok(0)
        }
    }
}

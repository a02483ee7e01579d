//! `nmf generate` and `nmf dataset …`: trajectory datasets.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use nmf_core::{Gripper, Object};
use nmf_data::{DatasetSpec, SceneConfig, Setup, Shard, generate, inspect, merge};
use serde_json::json;

use crate::config::Config;
use crate::{ObjectArg, Output, load_object};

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
    let started = Instant::now();
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::WHOLE,
    };
    let seed = args.seed.unwrap_or(config.seed);
    let mut planner = config.planner.clone();
    if let Some(p) = args.planner {
        match p {
            PlannerArg::Rrt => {
                planner.planner = nmf_plan::PlannerKind::Rrt;
                planner.shortcut_attempts = 0;
            }
            PlannerArg::RrtConnect => planner.planner = nmf_plan::PlannerKind::RrtConnect,
        }
    }
    let scene = SceneConfig {
        stable_pose: config.grasps.stable_pose,
        place: config.dataset.place,
        bounds: config.dataset.bounds,
        anchors: config.grasps.anchors,
    };
    let spec = DatasetSpec {
        object: args.object.object.clone(),
        scale: args.object.scale,
        seed,
        trajectories: args.trajectories.unwrap_or(config.dataset.trajectories),
        retries: config.dataset.retries,
        chunk: config.dataset.chunk,
        scene: scene.clone(),
        planner,
        start: config.start.clone(),
        densify: config.densify.clone(),
        collision: config.collision_labels.clone(),
        roadmap: config.roadmap.clone(),
        near_goal: config.near_goal.clone(),
        config: serde_json::to_value(config)?,
    };
    if spec.trajectories == 0 {
        bail!("--trajectories must be at least 1");
    }
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = args.threads {
            if t == 0 {
                bail!("--threads must be at least 1");
            }
            b = b.num_threads(t);
        }
        b.build()?
    };
    let object = load_object(&args.object)?;
    let robot = crate::robot::load(config, None, None)?;
    let gripper = Gripper::franka(config.gripper.opening)?;
    let grasps = config.grasps.sampler(config.sdf, seed);
    let mut holds = crate::grasps::anchor_test(&object, config)?;
    let (setup, notes) = pool
        .install(|| {
            Setup::new(
                object,
                &scene,
                gripper,
                &grasps,
                robot,
                config.ik.options(seed),
                &mut *holds,
            )
        })
        .context("setting up the scene")?;
    for n in &notes {
        log::warn!("{n}");
    }
    log::info!("{} goals reachable", setup.goals_world.len());
    let chunks = spec.trajectories.div_ceil(spec.chunk);
    let mine: u64 = (0..chunks)
        .filter(|c| c % shard.count == shard.index)
        .map(|c| ((c + 1) * spec.chunk).min(spec.trajectories) - c * spec.chunk)
        .sum();
    let bar = indicatif::ProgressBar::new(mine).with_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} {msg} [{elapsed_precise}] {wide_bar} {pos}/{len} slots ({per_sec}, ETA {eta})",
        )
        .expect("valid template"),
    );
    bar.set_message(format!("generating {}", spec.object));
    let manifest = pool.install(|| {
        generate(&args.out, &setup, &spec, shard, args.resume, &|done| {
            bar.set_position(done);
            // What is left once every slot is done: the roadmap labels (whole runs).
            if done == mine && shard.count == 1 && spec.roadmap.neighbours > 0 {
                bar.set_message(format!("roadmap labels of {}", spec.object));
            }
        })
    });
    bar.finish_and_clear();
    let manifest = manifest?;
    let seconds = started.elapsed().as_secs_f64();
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
            spec.object,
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
            let m = merge(dir, |spec| {
                let invalid = |e: &dyn std::fmt::Display| {
                    nmf_data::Error::Invalid(format!("{}: {e}", dir.display()))
                };
                let config: Config =
                    serde_json::from_value(spec.config.clone()).map_err(|e| invalid(&e))?;
                let object = Object::resolve(&spec.object, spec.scale).map_err(|e| invalid(&e))?;
                let gripper = Gripper::franka(config.gripper.opening).map_err(|e| invalid(&e))?;
                nmf_data::place_scene(object, &spec.scene, gripper, &config.sdf)
            })?;
            out.emit(&json!({ "manifest": dir.join("manifest.json").display().to_string(), "counts": m.counts, "files": m.files.len() }), || {
                format!("merged {} files into {}", m.files.len(), dir.join("manifest.json").display())
            })?;
            Ok(0)
        }
    }
}

/// The first `n` trajectories of a dataset (TCP positions in the object frame with their
/// labels) and its object.
#[cfg(feature = "rerun")]
fn record(dir: &Path, n: usize, path: &Path) -> Result<usize> {
    use nmf_data::files::{read_f32_column, read_i64_column};
    let manifest = nmf_data::open(dir)?;
    let object = Object::resolve(&manifest.spec.object, manifest.spec.scale)?;
    let Some(file) = manifest
        .files
        .keys()
        .find(|f| f.starts_with("trajectories-"))
    else {
        bail!("{}: the manifest lists no trajectory file", dir.display());
    };
    let file = dir.join(file);
    let ids = read_i64_column(&file, "trajectory")?;
    let col = |name: &str| read_f32_column(&file, name);
    let (r11, r21, r31) = (col("r11")?, col("r21")?, col("r31")?);
    let (r12, r22, r32) = (col("r12")?, col("r22")?, col("r32")?);
    let (tx, ty, tz, length) = (col("tx")?, col("ty")?, col("tz")?, col("path_length")?);
    let tcp_z = nmf_core::gripper::TCP_Z as f32;
    let mut out: Vec<nmf_viz::recording::Trajectory> = Vec::new();
    for i in 0..ids.len() {
        if i == 0 || ids[i] != ids[i - 1] {
            if out.len() == n {
                break;
            }
            out.push(nmf_viz::recording::Trajectory {
                tcp: Vec::new(),
                path_length: Vec::new(),
            });
        }
        // The approach axis is the third rotation column, a × b of the first two.
        let (a, b) = ([r11[i], r21[i], r31[i]], [r12[i], r22[i], r32[i]]);
        let z = [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ];
        let t = out.last_mut().expect("pushed above");
        t.tcp.push([
            tx[i] + tcp_z * z[0],
            ty[i] + tcp_z * z[1],
            tz[i] + tcp_z * z[2],
        ]);
        t.path_length.push(length[i]);
    }
    nmf_viz::recording::record_dataset(path, &object, &out)?;
    Ok(out.len())
}

#[cfg(not(feature = "rerun"))]
fn record(_: &Path, _: usize, _: &Path) -> Result<usize> {
    bail!("{}", crate::NO_RERUN)
}

//! `nmf eval reach`: reaching episodes with the learned cost or the oracle; `nmf eval
//! grasp`: grasp trials in physics; `nmf eval basins`: the learned cost's precision at
//! its goals.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand, ValueEnum};
use nmf_core::object::BUILTIN_OBJECTS;
use nmf_pipeline::eval::{
    BasinsRequest, CloudSource, GraspRequest, ReachRequest, basins, grasp, reach,
};
use nmf_pipeline::{Config, ObjectRef};
use nmf_sim::Mode;
use serde_json::json;

use crate::Output;

#[derive(Subcommand)]
pub enum EvalCommand {
    /// Reaching episodes (static or moving object): pose errors to the closest grasp
    /// over time, collisions, joint-limit violations; steps.csv, episodes.json,
    /// curves.png, summary.json (and the control-step latency in timing.csv and
    /// timing.json) in --out.
    Reach(ReachArgs),
    /// Grasp trials (the paper's success table): per trial the object at a random place
    /// on the table, a grasp from the learned cost (cross-entropy search over SE(3)) and
    /// from the oracle (the best ground-truth grasp the arm reaches), pose-reaching MPC
    /// from home to it, then a physics trial (close, lift 0.15 m, hold 2 s). trials.json,
    /// table.md and table.json in --out.
    Grasp(GraspArgs),
    /// The learned grasp cost's precision at its goals: from poses 5 mm and 5° off each
    /// of the dataset's goals, the grasp trials' local search (descent on V̂ + w_c·[p̂ ≥
    /// τ]) to a local minimum, and that minimum's distance to the goal. basins.json in
    /// --out, when given.
    Basins(BasinArgs),
}

#[derive(Args)]
pub struct BasinArgs {
    /// Model directory written by `nmf train`.
    #[arg(long, value_name = "MODEL_DIR")]
    model: PathBuf,
    /// The dataset whose goals are measured (default: the model's first dataset).
    #[arg(long, value_name = "DATASET_DIR")]
    data: Option<PathBuf>,
    /// Starts per goal.
    #[arg(long, default_value_t = 8)]
    starts: usize,
    /// Random seed of the starts and the object's cloud (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory for basins.json (created; an existing one is not overwritten).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

#[derive(Args)]
pub struct GraspArgs {
    /// Model directories written by `nmf train` (repeat for several objects: each object
    /// uses the model trained on it). Not needed with --oracle.
    #[arg(long, value_name = "MODEL_DIR")]
    model: Vec<PathBuf>,
    /// Objects (built-in names or OBJ/STL/DAE paths; repeat for several; `all` = the five
    /// built-ins). Default: the models' objects.
    #[arg(long)]
    object: Vec<String>,
    /// Scale of meshes given with --object.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Trials per object and grasp source.
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Random seed of the placements, the search and the MPPI noise (default: the
    /// config's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory (created; an existing run there is not overwritten).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Only the oracle's trials (no model needed).
    #[arg(long)]
    oracle: bool,
    /// Only the learned cost's trials, without the oracle's (which are the same for
    /// every model on the same objects, seed and configuration).
    #[arg(long, conflicts_with = "oracle")]
    no_oracle: bool,
    /// Use the one --model on every --object, also those it was not trained on (a model
    /// trained on many objects, tried on unseen ones).
    #[arg(long)]
    unseen: bool,
    /// Static: the object at rest, a grasp searched on the learned cost, reached through
    /// a pre-grasp. Dynamic: the object on a conveyor belt (reach.speed), the arm driven
    /// by MPPI on the learned cost itself (the oracle: reaching its grasp as it moves),
    /// the fingers closing by the close rule (trial.close_cost, trial.close_speed, and
    /// trial.close_window: once the cost has stopped falling).
    #[arg(long, value_enum, default_value = "static")]
    mode: ModeArg,
    /// The cloud the learned cost encodes: the object's whole surface (the paper's), or
    /// what the simulated depth camera ([camera]: a pinhole at camera.eye, with depth
    /// noise and dropout) sees of it where each episode or trial starts.
    #[arg(long, value_enum, default_value = "surface")]
    cloud: CloudArg,
}

#[derive(Clone, Copy, ValueEnum)]
enum CloudArg {
    Surface,
    Camera,
}

impl From<CloudArg> for CloudSource {
    fn from(c: CloudArg) -> CloudSource {
        match c {
            CloudArg::Surface => CloudSource::Surface,
            CloudArg::Camera => CloudSource::Camera,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    Static,
    Dynamic,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::Static => Mode::Static,
            ModeArg::Dynamic => Mode::Dynamic,
        }
    }
}

#[derive(Args)]
pub struct ReachArgs {
    /// Model directory written by `nmf train` (not needed with --oracle).
    #[arg(long, value_name = "MODEL_DIR")]
    model: Option<PathBuf>,
    /// The object: a built-in name or an OBJ/STL/DAE path (default: the model's first
    /// dataset's object).
    #[arg(long)]
    object: Option<String>,
    /// Scale of a mesh given with --object.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Static object, or one moving with a constant velocity.
    #[arg(long, value_enum, default_value = "static")]
    mode: ModeArg,
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Steps per episode (default: the config's reach.steps).
    #[arg(long)]
    steps: Option<usize>,
    /// Random seed of the episodes and the MPPI noise (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory (created; an existing run there is not overwritten).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Pose reaching to the ground-truth closest grasp instead of the learned cost.
    #[arg(long)]
    oracle: bool,
    /// The cloud the learned cost encodes: the object's whole surface (the paper's), or
    /// what the simulated depth camera ([camera]: a pinhole at camera.eye, with depth
    /// noise and dropout) sees of it where each episode or trial starts.
    #[arg(long, value_enum, default_value = "surface")]
    cloud: CloudArg,
    /// Also write each episode as a Rerun recording, episode-NNN.rrd (needs a build with
    /// `--features rerun`).
    #[arg(long)]
    record: bool,
}

pub fn run(out: &Output, config: &Config, command: &EvalCommand) -> Result<()> {
    match command {
        EvalCommand::Reach(args) => run_reach(out, config, args),
        EvalCommand::Grasp(args) => run_grasp(out, config, args),
        EvalCommand::Basins(args) => run_basins(out, config, args),
    }
}

fn run_basins(out: &Output, config: &Config, args: &BasinArgs) -> Result<()> {
    let request = BasinsRequest {
        model: args.model.clone(),
        data: args.data.clone(),
        starts: args.starts,
        seed: args.seed,
        out: args.out.clone(),
    };
    let s = basins(config, &request)?;
    out.emit(&s, || {
        format!(
            "{}: {} goals x {} starts {:.0} mm / {:.0} deg off each ({} clear of object and table); the local minimum to its goal: median {:.1} mm / {:.1} deg, 90th percentile {:.1} mm / {:.1} deg; {} starts took no step; the cost at the goals: median {:.4}, largest {:.4} ({} goals with p >= tau)",
            s.object,
            s.goals,
            s.starts_per_goal,
            s.start_translation * 1e3,
            s.start_rotation_deg,
            s.starts,
            s.translation_median * 1e3,
            s.rotation_deg_median,
            s.translation_p90 * 1e3,
            s.rotation_deg_p90,
            s.starts_without_a_step,
            s.goal_cost_median,
            s.goal_cost_max,
            s.goals_marked_colliding,
        )
    })
}

fn run_reach(out: &Output, config: &Config, args: &ReachArgs) -> Result<()> {
    let request = ReachRequest {
        model: args.model.clone(),
        object: args.object.as_ref().map(|o| ObjectRef::new(o, args.scale)),
        mode: args.mode.into(),
        episodes: args.episodes,
        steps: args.steps,
        seed: args.seed,
        out: args.out.clone(),
        oracle: args.oracle,
        cloud: args.cloud.into(),
        record: args.record,
    };
    let r = reach(config, &request)?;
    let (s, timing) = (&r.summary, &r.timing);
    let brief = json!({
        "out": args.out, "episodes": s.episodes, "reached": s.reached, "reached_rate": s.reached_rate,
        "final_translation_error": s.final_translation_error, "final_rotation_error_deg": s.final_rotation_error_deg,
        "collisions_at_end": s.collisions_at_end, "limit_violation_steps": s.limit_violation_steps,
        "timing": timing,
    });
    out.emit(&brief, || {
        format!(
            "{} {} ({}): reached {}/{} ({:.0} %) within {} m and {} deg; final error median {:.4} m, {:.1} deg; {} episodes in collision at the end, {} limit-violation steps, {} discarded samples; control step median {:.1} ms, p99 {:.1} ms ({:.0} % in the task cost)\nwrote steps.csv, timing.csv, timing.json, episodes.json, curves.png and summary.json to {}",
            r.object,
            r.mode.describe(),
            if r.oracle { "oracle" } else { "learned" },
            s.reached,
            s.episodes,
            100.0 * s.reached_rate,
            s.reach_translation,
            s.reach_rotation_deg,
            s.final_translation_error.median,
            s.final_rotation_error_deg.median,
            s.collisions_at_end,
            s.limit_violation_steps,
            s.discarded_samples,
            1e3 * timing.control_median_seconds,
            1e3 * timing.control_p99_seconds,
            100.0 * timing.task_share,
            args.out.display()
        )
    })
}

fn run_grasp(out: &Output, config: &Config, args: &GraspArgs) -> Result<()> {
    let mut objects = Vec::new();
    for o in &args.object {
        if o == "all" {
            objects.extend(BUILTIN_OBJECTS.iter().map(|b| ObjectRef::new(*b, 1.0)));
        } else {
            objects.push(ObjectRef::new(o, args.scale));
        }
    }
    let request = GraspRequest {
        models: args.model.clone(),
        objects,
        trials: args.trials,
        seed: args.seed,
        out: args.out.clone(),
        oracle: args.oracle,
        no_oracle: args.no_oracle,
        mode: args.mode.into(),
        cloud: args.cloud.into(),
        unseen: args.unseen,
    };
    let doc = grasp(config, &request)?;
    let table = doc.markdown();
    out.emit(&doc, || {
        format!(
            "grasp success, {} object, the learned cost from the {} ({} trials per cell; success = carried up {} m and held {} s, moving less than {} m and {} deg in the hand):\n{table}wrote trials.json, table.md and table.json to {}",
            doc.mode.describe(),
            doc.cloud.describe(),
            args.trials,
            config.physics.lift,
            config.physics.hold_seconds,
            config.physics.tolerance_translation,
            config.physics.tolerance_rotation_deg,
            args.out.display()
        )
    })
}

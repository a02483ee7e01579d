//! `nmf eval reach`: reaching episodes with the learned cost or the oracle; `nmf eval
//! grasp`: grasp trials in physics; `nmf eval basins`: the learned cost's precision at
//! its goals.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use nmf_core::Gripper;
use nmf_core::object::BUILTIN_OBJECTS;
use nmf_model::ValueField;
use nmf_model::metrics::quantile;
use nmf_mpc::Mppi;
use nmf_sim::{
    Bench, Controller, EpisodeResult, GraspSource, GraspSummary, GraspTrial, Mode, PhysicsObject,
    summarise, summarise_grasps, timing,
};
use serde_json::json;

use crate::Output;
use crate::config::Config;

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
    /// Objects (built-in names or OBJ/STL paths; repeat for several; `all` = the five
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
    /// Static: the object at rest, a grasp searched on the learned cost, reached through
    /// a pre-grasp. Dynamic: the object on a conveyor belt (reach.speed), the arm driven
    /// by MPPI on the learned cost itself (the oracle: reaching its grasp as it moves),
    /// the fingers closing by the close rule (trial.close_cost, trial.close_speed).
    #[arg(long, value_enum, default_value = "static")]
    mode: ModeArg,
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
    /// The object: a built-in name or an OBJ/STL path (default: the model's first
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
    /// Also write each episode as a Rerun recording, episode-NNN.rrd (needs a build with
    /// `--features rerun`).
    #[arg(long)]
    record: bool,
}

fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    nmf_core::io::write_atomically(path, write)
        .with_context(|| format!("writing {}", path.display()))
}

fn steps_csv(w: &mut dyn Write, results: &[EpisodeResult]) -> std::io::Result<()> {
    writeln!(
        w,
        "episode,step,time,translation_error,rotation_error_deg,grasp,gripper_collision,arm_collision,limit_violation,predicted_path_length,predicted_collision,discarded"
    )?;
    let opt = |v: Option<f32>| v.map(|v| format!("{v:.5}")).unwrap_or_default();
    for r in results {
        for s in &r.steps {
            writeln!(
                w,
                "{},{},{:.3},{:.6},{:.4},{},{},{},{},{},{},{}",
                s.episode,
                s.step,
                s.time,
                s.translation_error,
                s.rotation_error_deg,
                s.grasp,
                s.gripper_collision as u8,
                s.arm_collision as u8,
                s.limit_violation as u8,
                opt(s.predicted.map(|p| p.path_length)),
                opt(s.predicted.map(|p| p.collision)),
                s.discarded
            )?;
        }
    }
    Ok(())
}

fn timing_csv(w: &mut dyn Write, results: &[EpisodeResult]) -> std::io::Result<()> {
    writeln!(w, "episode,step,control_seconds,task_seconds")?;
    for r in results {
        for s in &r.steps {
            writeln!(
                w,
                "{},{},{:.6},{:.6}",
                s.episode, s.step, s.control_seconds, s.task_seconds
            )?;
        }
    }
    Ok(())
}

pub fn run(out: &Output, config: &Config, command: &EvalCommand) -> Result<()> {
    match command {
        EvalCommand::Reach(args) => run_reach(out, config, args),
        EvalCommand::Grasp(args) => run_grasp(out, config, args),
        EvalCommand::Basins(args) => run_basins(out, config, args),
    }
}

fn run_basins(out: &Output, config: &Config, args: &BasinArgs) -> Result<()> {
    if args.starts == 0 {
        bail!("--starts must be at least 1");
    }
    let target = args
        .out
        .as_ref()
        .map(|d| unfinished(d, "basins.json"))
        .transpose()?;
    let field = ValueField::load(&args.model)?;
    let data = match &args.data {
        Some(d) => d.clone(),
        None => match field.description.datasets.first() {
            Some(d) => d.dir.clone(),
            None => bail!(
                "{}: the model names no dataset; give --data",
                args.model.display()
            ),
        },
    };
    let manifest = nmf_data::read_manifest(&data.join("manifest.json"))?;
    let object = nmf_core::Object::resolve(&manifest.spec.object, manifest.spec.scale)?;
    let goals = manifest
        .goals
        .iter()
        .map(nmf_core::se3::pose_from_matrix)
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| format!("{}: goals", data.display()))?;
    let seed = args.seed.unwrap_or(config.seed);
    let embedded = field.embed_object(&object, seed)?;
    let collision = (config.cost.grasp_collision, config.cost.grasp_threshold);
    let checker = nmf_core::CollisionChecker::new(Gripper::franka(config.gripper.opening)?);
    let Some(object_pose) = manifest.pose_on_table() else {
        bail!(
            "{}: the manifest records no table plane (made before them); generate the dataset again",
            data.display()
        );
    };
    let basins = nmf_sim::goal_basins(
        &embedded,
        &object,
        &checker,
        &object_pose,
        &goals,
        collision,
        &config.trial,
        args.starts,
        seed,
    );
    let all = |f: &dyn Fn(&nmf_sim::GoalBasin) -> &Vec<f64>| -> Vec<f64> {
        basins.iter().flat_map(|b| f(b).iter().copied()).collect()
    };
    let (mut t, mut r) = (all(&|b| &b.translation), all(&|b| &b.rotation_deg));
    let mut goal_costs: Vec<f64> = basins.iter().map(|b| b.goal_cost).collect();
    let [t50, t90, r50, r90, c50, c100] = [
        quantile(&mut t, 0.5),
        quantile(&mut t, 0.9),
        quantile(&mut r, 0.5),
        quantile(&mut r, 0.9),
        quantile(&mut goal_costs, 0.5),
        quantile(&mut goal_costs, 1.0),
    ];
    let starts: usize = basins.iter().map(|b| b.steps.len()).sum();
    let stuck = basins
        .iter()
        .flat_map(|b| &b.steps)
        .filter(|&&s| s == 0)
        .count();
    let walled = basins
        .iter()
        .filter(|b| b.goal_cost >= 0.5 * config.cost.grasp_collision)
        .count();
    let summary = json!({
        "model": args.model.display().to_string(),
        "data": data.display().to_string(),
        "goals": goals.len(),
        "starts_per_goal": args.starts,
        "starts": starts,
        "starts_without_a_step": stuck,
        "goals_marked_colliding": walled,
        "start_translation": nmf_sim::BASIN_START_TRANSLATION,
        "start_rotation_deg": nmf_sim::BASIN_START_ROTATION_DEG,
        "translation_median": t50,
        "translation_p90": t90,
        "rotation_deg_median": r50,
        "rotation_deg_p90": r90,
        "goal_cost_median": c50,
        "goal_cost_max": c100,
    });
    if let Some(path) = &target {
        let doc = json!({ "summary": summary, "basins": basins });
        let _lock = nmf_core::io::lock_dir(path.parent().expect("a file in --out"))?;
        write_file(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &doc)?;
            Ok(())
        })?;
    }
    out.emit(&summary, || {
        format!(
            "{}: {} goals x {} starts {:.0} mm / {:.0} deg off each ({} clear of object and table); the local minimum to its goal: median {:.1} mm / {:.1} deg, 90th percentile {:.1} mm / {:.1} deg; {} starts took no step; the cost at the goals: median {:.4}, largest {:.4} ({} goals with p >= tau)",
            manifest.spec.object,
            goals.len(),
            args.starts,
            nmf_sim::BASIN_START_TRANSLATION * 1e3,
            nmf_sim::BASIN_START_ROTATION_DEG,
            starts,
            t50 * 1e3,
            r50,
            t90 * 1e3,
            r90,
            stuck,
            c50,
            c100,
            walled,
        )
    })
}

/// The path of a run's completion marker (the file it writes last) in `dir`; an error if
/// it exists, so a finished run is never overwritten.
/// The path of `marker` in `dir`, which must not hold a finished run.
fn unfinished(dir: &Path, marker: &str) -> Result<PathBuf> {
    let path = dir.join(marker);
    if path.exists() {
        bail!(
            "{}: a finished run is there; choose another --out",
            dir.display()
        );
    }
    Ok(path)
}

/// The bench of `object` and the MPPI controller of the config.
fn make_bench(config: &Config, object: nmf_core::Object, seed: u64) -> Result<(Bench, Mppi)> {
    let robot = crate::robot::load(config, None, None)?;
    let gripper_link = robot.link_index(crate::robot::gripper_link_name(config));
    let bench = Bench::new(
        object,
        config.grasps.stable_pose,
        Gripper::franka(config.gripper.opening)?,
        &config.grasps.sampler(config.sdf, seed),
        robot,
        config.robot.acceleration_limits.clone(),
        gripper_link,
        config.ik.options(seed),
    )?;
    let mut mpc_config = config.mpc.clone();
    mpc_config.seed = seed;
    let mpc = Mppi::new(
        &bench.robot,
        &bench.acceleration_limits,
        mpc_config,
        config.cost.clone(),
    )?;
    Ok((bench, mpc))
}

fn run_reach(out: &Output, config: &Config, args: &ReachArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let summary_path = unfinished(&args.out, "summary.json")?;
    if args.record && !cfg!(feature = "rerun") {
        bail!("--record: {}", crate::NO_RERUN);
    }
    let seed = args.seed.unwrap_or(config.seed);
    let mut reach = config.reach.clone();
    if let Some(s) = args.steps {
        reach.steps = s;
    }
    reach.validate().map_err(|e| match args.steps {
        Some(s) if e.to_string().contains("reach.steps") => {
            anyhow::anyhow!("--steps = {s} is out of range 1 ..= 1000000")
        }
        _ => e.into(),
    })?;
    let field = match (&args.model, args.oracle) {
        (Some(m), _) => Some(ValueField::load(m)?),
        (None, true) => None,
        (None, false) => bail!("--model is needed (or --oracle)"),
    };
    let (name, scale) = match (&args.object, &field) {
        (None, None) => bail!("--object is needed with --oracle and no --model"),
        (o, Some(f)) => crate::model::object_of(f, o.as_deref(), args.scale),
        (Some(o), None) => (o.clone(), args.scale),
    };
    let object = nmf_core::Object::resolve(&name, scale)?;
    let embedded = match (&field, args.oracle) {
        (Some(f), false) => Some(f.embed_object(&object, seed)?),
        _ => None,
    };
    let (bench, mut mpc) = make_bench(config, object, seed)?;
    let mode = Mode::from(args.mode);
    let controller = match &embedded {
        Some(e) => Controller::Learned(e),
        None => Controller::Oracle,
    };
    // Created here, once the arguments are checked; locked while this run writes.
    let _lock = nmf_core::io::lock_dir(&args.out)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = indicatif::ProgressBar::new((args.episodes * reach.steps) as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} steps (ETA {eta})",
        )
        .expect("valid template"),
    );
    let mut results = Vec::with_capacity(args.episodes);
    for i in 0..args.episodes {
        bar.set_message(format!("episode {}/{}", i + 1, args.episodes));
        let spec = bench.draw_episode(&reach, mode, mpc.config().dt, seed, i)?;
        let r = bench.run_episode(&reach, &mut mpc, &controller, &spec, &mut |_| bar.inc(1));
        log::info!(
            "episode {i}: final {:.4} m, {:.1} deg, reached {}",
            r.steps.last().map_or(f64::NAN, |s| s.translation_error),
            r.steps.last().map_or(f64::NAN, |s| s.rotation_error_deg),
            r.reached
        );
        results.push(r);
    }
    bar.finish_and_clear();
    let summary = summarise(&results, &reach, config.mpc.dt);
    let timing = timing(&results);
    write_file(&args.out.join("steps.csv"), |w| steps_csv(w, &results))?;
    write_file(&args.out.join("timing.csv"), |w| timing_csv(w, &results))?;
    write_file(&args.out.join("timing.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &timing).map_err(std::io::Error::other)
    })?;
    let specs: Vec<_> = results
        .iter()
        .map(|r| {
            json!({
                "spec": r.spec,
                "reached": r.reached,
                "within_thresholds": r.within_thresholds,
                "collision_at_end": r.collision_at_end,
            })
        })
        .collect();
    write_file(&args.out.join("episodes.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &specs).map_err(std::io::Error::other)
    })?;
    let doc = json!({
        "object": name,
        "model": args.model,
        "controller": if args.oracle { "oracle" } else { "learned" },
        "mode": mode,
        "seed": seed,
        "mpc": config.mpc,
        "cost": config.cost,
        "reach": reach,
        "summary": summary,
    });
    let label = if args.oracle { "oracle" } else { "learned" };
    let series = |c| [nmf_viz::Series { label, curve: c }];
    nmf_viz::reach_curves(
        &args.out.join("curves.png"),
        &format!(
            "{name}, {} object: error to the closest grasp (mean, 25-75 % band)",
            mode.describe()
        ),
        config.mpc.dt,
        &series(&summary.translation_error),
        &series(&summary.rotation_error_deg),
    )?;
    #[cfg(feature = "rerun")]
    if args.record {
        for r in &results {
            nmf_viz::recording::record_episode(
                &args.out.join(format!("episode-{:03}.rrd", r.spec.index)),
                &bench.robot,
                &bench.object,
                &bench.grasps,
                bench.checker.gripper(),
                r,
            )?;
        }
    }
    // summary.json last: its presence marks a complete run.
    write_file(&summary_path, |w| {
        serde_json::to_writer_pretty(&mut *w, &doc).map_err(std::io::Error::other)
    })?;
    let s = &summary;
    let brief = json!({
        "out": args.out, "episodes": s.episodes, "reached": s.reached, "reached_rate": s.reached_rate,
        "final_translation_error": s.final_translation_error, "final_rotation_error_deg": s.final_rotation_error_deg,
        "collisions_at_end": s.collisions_at_end, "limit_violation_steps": s.limit_violation_steps,
        "timing": timing,
    });
    out.emit(&brief, || {
        format!(
            "{} {} ({}): reached {}/{} ({:.0} %) within {} m and {} deg; final error median {:.4} m, {:.1} deg; {} episodes in collision at the end, {} limit-violation steps, {} discarded samples; control step median {:.1} ms, p99 {:.1} ms ({:.0} % in the task cost)\nwrote steps.csv, timing.csv, timing.json, episodes.json, curves.png and summary.json to {}",
            name,
            mode.describe(),
            if args.oracle { "oracle" } else { "learned" },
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

/// One object's trials of one grasp source.
struct SourceRun {
    object: String,
    source: &'static str,
    trials: Vec<GraspTrial>,
    summary: GraspSummary,
}

fn run_grasp(out: &Output, config: &Config, args: &GraspArgs) -> Result<()> {
    if args.trials == 0 {
        bail!("--trials must be at least 1");
    }
    let table_path = unfinished(&args.out, "table.json")?;
    if !args.oracle && args.model.is_empty() {
        bail!("--model is needed (or --oracle)");
    }
    let seed = args.seed.unwrap_or(config.seed);
    let mode = Mode::from(args.mode);
    let fields = if args.oracle {
        Vec::new()
    } else {
        args.model
            .iter()
            .map(|m| ValueField::load(m).map(|f| (m.clone(), f)))
            .collect::<Result<Vec<_>, _>>()?
    };
    // (name, scale) of every object.
    let mut objects: Vec<(String, f64)> = Vec::new();
    for o in &args.object {
        if o == "all" {
            objects.extend(BUILTIN_OBJECTS.iter().map(|b| (b.to_string(), 1.0)));
        } else {
            objects.push((o.clone(), args.scale));
        }
    }
    if objects.is_empty() {
        for (_, f) in &fields {
            objects.push(crate::model::object_of(f, None, 1.0));
        }
    }
    if objects.is_empty() {
        bail!("--object is needed with --oracle");
    }
    let model_for = |name: &str| {
        fields
            .iter()
            .find(|(_, f)| f.description.datasets.iter().any(|d| d.object == name))
    };
    if !args.oracle
        && let Some((name, _)) = objects.iter().find(|(n, _)| model_for(n).is_none())
    {
        bail!(
            "no --model was trained on {name} (models: {})",
            args.model
                .iter()
                .map(|m| m.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let sources = if args.oracle { 1 } else { 2 };
    // Created here, once the arguments are checked; locked while this run writes.
    let _lock = nmf_core::io::lock_dir(&args.out)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = indicatif::ProgressBar::new((objects.len() * sources * args.trials) as u64)
        .with_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} trials (ETA {eta})",
            )
            .expect("valid template"),
        );
    let mut runs: Vec<SourceRun> = Vec::new();
    for (name, scale) in &objects {
        let object = nmf_core::Object::resolve(name, *scale)?;
        let physics = PhysicsObject::new(&object)?;
        let (bench, mut mpc) = make_bench(config, object, seed)?;
        let embedded = match model_for(name) {
            Some((_, f)) if !args.oracle => Some(f.embed_object(&bench.object, seed)?),
            _ => None,
        };
        let mut list: Vec<(&'static str, GraspSource)> = vec![("oracle", GraspSource::Oracle)];
        if let Some(e) = &embedded {
            list.push(("learned", GraspSource::Learned(e)));
        }
        for (label, source) in &list {
            let mut trials = Vec::with_capacity(args.trials);
            for i in 0..args.trials {
                bar.set_message(format!("{name} {label} {}/{}", i + 1, args.trials));
                let t = bench.grasp_trial(
                    &physics,
                    source,
                    mode,
                    &mut mpc,
                    &config.trial,
                    &config.reach,
                    &config.physics,
                    seed,
                    i,
                )?;
                match (&t.attempt, &t.error) {
                    (Some(a), _) => log::info!(
                        "{name} {label} trial {i}: target {:.4} m / {:.1} deg from a grasp, reached to {:.4} m / {:.1} deg in {:.1} s, {:?}",
                        a.target_translation_error,
                        a.target_rotation_error_deg,
                        a.reach_translation_error,
                        a.reach_rotation_error_deg,
                        a.reach_seconds,
                        a.physics.outcome
                    ),
                    (None, e) => log::info!("{name} {label} trial {i}: no grasp tried: {e:?}"),
                }
                trials.push(t);
                bar.inc(1);
            }
            runs.push(SourceRun {
                object: name.clone(),
                source: label,
                summary: summarise_grasps(&trials),
                trials,
            });
        }
    }
    bar.finish_and_clear();
    let trials: Vec<_> = runs
        .iter()
        .flat_map(|r| {
            r.trials
                .iter()
                .map(|t| json!({ "object": r.object, "source": r.source, "trial": t }))
        })
        .collect();
    write_file(&args.out.join("trials.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &trials).map_err(std::io::Error::other)
    })?;
    let cell = |object: &str, source: &str| {
        runs.iter()
            .find(|r| r.object == object && r.source == source)
            .map(|r| &r.summary)
    };
    let mut rows = Vec::new();
    for (name, _) in &objects {
        let (o, l) = (cell(name, "oracle"), cell(name, "learned"));
        rows.push(json!({ "object": name, "oracle": o, "learned": l }));
    }
    let summaries: Vec<(String, &'static str, &GraspSummary)> = runs
        .iter()
        .map(|r| (r.object.clone(), r.source, &r.summary))
        .collect();
    let table = grasp_table(&summaries);
    write_file(&args.out.join("table.md"), |w| {
        w.write_all(table.as_bytes())
    })?;
    let doc = json!({
        "models": args.model,
        "seed": seed,
        "mode": mode,
        "trial": config.trial,
        "physics": config.physics,
        "place_x": config.reach.place_x,
        "place_y": config.reach.place_y,
        "table": rows,
    });
    // table.json last: its presence marks a complete run.
    write_file(&table_path, |w| {
        serde_json::to_writer_pretty(&mut *w, &doc).map_err(std::io::Error::other)
    })?;
    out.emit(&doc, || {
        format!(
            "grasp success, {} object ({} trials per cell; success = carried up {} m and held {} s, moving less than {} m and {} deg in the hand):\n{table}wrote trials.json, table.md and table.json to {}",
            mode.describe(),
            args.trials,
            config.physics.lift,
            config.physics.hold_seconds,
            config.physics.tolerance_translation,
            config.physics.tolerance_rotation_deg,
            args.out.display()
        )
    })
}

/// A success count with its rate and 95 % interval: "7/20 (35 %; 18–57 %)".
pub fn rate_cell(s: &GraspSummary) -> String {
    format!(
        "{}/{} ({:.0} %; {:.0}–{:.0} %)",
        s.successes,
        s.trials,
        100.0 * s.success_rate,
        100.0 * s.success_interval[0],
        100.0 * s.success_interval[1]
    )
}

/// The grasp-trial tables in Markdown: success per object and source with its 95 %
/// interval, then every run's outcomes.
pub fn grasp_table(runs: &[(String, &str, &GraspSummary)]) -> String {
    let mut objects: Vec<&str> = Vec::new();
    for (o, _, _) in runs {
        if !objects.contains(&o.as_str()) {
            objects.push(o);
        }
    }
    let find = |o: &str, src: &str| {
        runs.iter()
            .find(|(ro, rs, _)| ro == o && *rs == src)
            .map(|r| r.2)
    };
    let mut t = String::from(
        "| object | oracle (95 % interval) | learned (95 % interval) |\n|---|---:|---:|\n",
    );
    for o in &objects {
        let text = |s: Option<&GraspSummary>| s.map_or("—".to_string(), rate_cell);
        t.push_str(&format!(
            "| {o} | {} | {} |\n",
            text(find(o, "oracle")),
            text(find(o, "learned"))
        ));
    }
    t.push_str(
        "\n| object | source | held | knocked | missed | dropped | slipped | no grasp | held after a knock | robust | perturbations held |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (o, src, s) in runs {
        t.push_str(&format!(
            "| {o} | {src} | {} | {} | {} | {} | {} | {} | {} | {} | {}/{} |\n",
            s.held,
            s.knocked,
            s.missed,
            s.dropped,
            s.slipped,
            s.no_grasp,
            s.held_after_knock,
            s.robust,
            s.perturbations_held,
            s.perturbations
        ));
    }
    t
}

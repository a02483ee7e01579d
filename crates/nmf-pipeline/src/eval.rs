//! The evaluations: reaching episodes with the learned cost or the oracle, grasp trials
//! in physics, and the learned cost's precision at its goals.

use std::io::Write;
use std::path::{Path, PathBuf};

use nmf_core::Gripper;
use nmf_model::ValueField;
use nmf_model::metrics::quantile;
use nmf_mpc::Mppi;
use nmf_sim::{
    Bench, Controller, EpisodeResult, GraspSource, GraspSummary, GraspTrial, Mode, PhysicsObject,
    Summary, Timing, summarise, summarise_grasps, timing,
};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Context, Error, Result, invalid};

/// Reaching episodes with the learned cost or the oracle; `None` takes the
/// configuration's value.
#[derive(Clone, Debug)]
pub struct ReachRequest {
    /// Model directory written by `train` (not needed with `oracle`).
    pub model: Option<PathBuf>,
    /// The object (default: the model's first dataset's).
    pub object: Option<ObjectRef>,
    /// Static object, or one moving with a constant velocity.
    pub mode: Mode,
    pub episodes: usize,
    /// Steps per episode (`reach.steps`).
    pub steps: Option<usize>,
    /// Random seed of the episodes and the MPPI noise (`seed`).
    pub seed: Option<u64>,
    /// Output directory (created; a finished run there is not overwritten).
    pub out: PathBuf,
    /// Pose reaching to the ground-truth closest grasp instead of the learned cost.
    pub oracle: bool,
    /// The cloud the learned cost encodes.
    pub cloud: CloudSource,
    /// Also write each episode as a Rerun recording (feature `rerun`).
    pub record: bool,
}

/// The point cloud the learned fields encode in an evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CloudSource {
    /// A sample of the object's whole surface (the paper's).
    #[default]
    Surface,
    /// What the depth camera (`[camera]`, at `camera.eye`) sees of the object where the
    /// episode or trial starts; a moving object is seen once, at its start.
    Camera,
}

impl CloudSource {
    /// "whole surface" or "camera view", for people.
    pub fn describe(self) -> &'static str {
        match self {
            CloudSource::Surface => "whole surface",
            CloudSource::Camera => "camera view",
        }
    }
}

/// The learned fields of `object` as the camera sees it standing at `pose` (world), for
/// episode or trial `index` (its own noise and dropout).
fn embed_camera_view(
    field: &ValueField,
    object: &nmf_core::Object,
    camera: &nmf_core::camera::Camera,
    pose: &nmf_core::Pose,
    seed: u64,
    index: usize,
) -> Result<nmf_model::Embedded> {
    let view = camera.view_of(object, pose);
    let seed = nmf_core::seed::mix(seed ^ nmf_core::seed::mix(0x6361_6d00 + index as u64));
    field
        .embed_view(object, camera, &view, seed)
        .with_context(|| format!("episode or trial {index}: the camera's view"))
}

/// A finished reaching run: what summary.json holds, and the control step's latency.
#[derive(Clone, Debug, Serialize)]
pub struct ReachResult {
    pub object: String,
    pub oracle: bool,
    pub mode: Mode,
    pub summary: Summary,
    pub timing: Timing,
    pub out: PathBuf,
}

/// Grasp trials in physics, per object and grasp source.
#[derive(Clone, Debug)]
pub struct GraspRequest {
    /// Model directories (each object uses the model trained on it); none with `oracle`.
    pub models: Vec<PathBuf>,
    /// Objects (default: the models' objects).
    pub objects: Vec<ObjectRef>,
    /// Trials per object and grasp source.
    pub trials: usize,
    /// Random seed of the placements, the search and the MPPI noise (`seed`).
    pub seed: Option<u64>,
    /// Output directory (created; a finished run there is not overwritten).
    pub out: PathBuf,
    /// Only the oracle's trials (no model needed).
    pub oracle: bool,
    /// Only the learned cost's trials: the oracle's are the same for every model on the
    /// same objects, seed and configuration, so a second model's run can skip them.
    pub no_oracle: bool,
    /// Static: a grasp searched on the learned cost and reached through a pre-grasp;
    /// dynamic: the object on a conveyor belt, the arm driven by the learned cost itself.
    pub mode: Mode,
    /// The cloud the learned cost encodes.
    pub cloud: CloudSource,
    /// The one model given takes every object, also those it was not trained on (a
    /// model of many objects on unseen ones); otherwise each object needs the model
    /// trained on it.
    pub unseen: bool,
}

/// One object's row of the grasp table.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GraspRow {
    pub object: String,
    pub oracle: Option<GraspSummary>,
    pub learned: Option<GraspSummary>,
}

/// table.json of a grasp run: the settings and the table.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GraspTable {
    pub models: Vec<PathBuf>,
    pub seed: u64,
    pub mode: Mode,
    /// The cloud the learned cost encoded (tables written before it: the surface).
    #[serde(default)]
    pub cloud: CloudSource,
    /// The depth camera, for camera views.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<nmf_core::camera::Camera>,
    pub trial: nmf_sim::GraspTrialConfig,
    pub physics: nmf_sim::PhysicsConfig,
    pub place_x: [f64; 2],
    pub place_y: [f64; 2],
    pub table: Vec<GraspRow>,
}

impl GraspTable {
    /// The table.json of the grasp run in `dir`.
    pub fn read(dir: &Path) -> Result<GraspTable> {
        crate::read_json(&dir.join("table.json"))
    }

    /// The table in Markdown: success per object and source with its 95 % interval,
    /// then every run's outcomes.
    pub fn markdown(&self) -> String {
        let text = |s: &Option<GraspSummary>| s.as_ref().map_or("—".to_string(), rate_cell);
        let mut t = String::from(
            "| object | oracle (95 % interval) | learned (95 % interval) |\n|---|---:|---:|\n",
        );
        for r in &self.table {
            t.push_str(&format!(
                "| {} | {} | {} |\n",
                r.object,
                text(&r.oracle),
                text(&r.learned)
            ));
        }
        t.push_str(
            "\n| object | source | held | knocked | missed | dropped | slipped | no grasp | held after a knock | robust | perturbations held | chosen pose to a true grasp (median) | chosen poses that are grasps |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        let errors =
            |s: &GraspSummary| match (s.target_translation_median, s.target_rotation_median_deg) {
                (Some(t), Some(r)) => format!("{:.1} mm, {r:.1}°", 1000.0 * t),
                _ => "—".to_string(),
            };
        for r in &self.table {
            for (src, s) in [("oracle", &r.oracle), ("learned", &r.learned)] {
                let Some(s) = s else { continue };
                t.push_str(&format!(
                    "| {} | {src} | {} | {} | {} | {} | {} | {} | {} | {} | {}/{} | {} | {}/{} |\n",
                    r.object,
                    s.held,
                    s.knocked,
                    s.missed,
                    s.dropped,
                    s.slipped,
                    s.no_grasp,
                    s.held_after_knock,
                    s.robust,
                    s.perturbations_held,
                    s.perturbations,
                    errors(s),
                    s.target_grasps,
                    s.trials - s.no_grasp
                ));
            }
        }
        t
    }
}

/// The learned cost's precision at a dataset's goals.
#[derive(Clone, Debug)]
pub struct BasinsRequest {
    /// Model directory written by `train`.
    pub model: PathBuf,
    /// The dataset whose goals are measured (default: the model's first dataset).
    pub data: Option<PathBuf>,
    /// Starts per goal.
    pub starts: usize,
    /// Random seed of the starts and the object's cloud (`seed`).
    pub seed: Option<u64>,
    /// Output directory for basins.json (created; a finished one is not overwritten).
    pub out: Option<PathBuf>,
}

/// The basins' figures (basins.json's summary).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BasinsResult {
    pub object: String,
    pub model: String,
    pub data: String,
    pub goals: usize,
    pub starts_per_goal: usize,
    pub starts: usize,
    pub starts_without_a_step: usize,
    pub goals_marked_colliding: usize,
    pub start_translation: f64,
    pub start_rotation_deg: f64,
    pub translation_median: f64,
    pub translation_p90: f64,
    pub rotation_deg_median: f64,
    pub rotation_deg_p90: f64,
    pub goal_cost_median: f64,
    pub goal_cost_max: f64,
}

fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    nmf_core::io::write_atomically(path, write)
        .with_context(|| format!("writing {}", path.display()))
}

fn write_pretty<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<()> {
    write_file(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)
    })
}

fn steps_csv(w: &mut dyn Write, results: &[EpisodeResult]) -> std::io::Result<()> {
    writeln!(
        w,
        "episode,step,time,translation_error,rotation_error_deg,grasp,path_length,gripper_collision,arm_collision,limit_violation,predicted_path_length,predicted_collision,discarded"
    )?;
    let opt = |v: Option<f32>| v.map(|v| format!("{v:.5}")).unwrap_or_default();
    for r in results {
        for s in &r.steps {
            writeln!(
                w,
                "{},{},{:.3},{:.6},{:.4},{},{:.6},{},{},{},{},{},{}",
                s.episode,
                s.step,
                s.time,
                s.translation_error,
                s.rotation_error_deg,
                s.grasp,
                s.path_length,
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

/// From poses 5 mm and 5° off each of the dataset's goals, the grasp trials' local
/// search on the learned grasp cost, and how far from its goal each ends.
pub fn basins(config: &Config, args: &BasinsRequest) -> Result<BasinsResult> {
    config.validate()?;
    if args.starts == 0 {
        invalid!("--starts must be at least 1");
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
            None => invalid!(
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
        invalid!(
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
    let summary = BasinsResult {
        object: manifest.spec.object.clone(),
        model: args.model.display().to_string(),
        data: data.display().to_string(),
        goals: goals.len(),
        starts_per_goal: args.starts,
        starts,
        starts_without_a_step: stuck,
        goals_marked_colliding: walled,
        start_translation: nmf_sim::BASIN_START_TRANSLATION,
        start_rotation_deg: nmf_sim::BASIN_START_ROTATION_DEG,
        translation_median: t50,
        translation_p90: t90,
        rotation_deg_median: r50,
        rotation_deg_p90: r90,
        goal_cost_median: c50,
        goal_cost_max: c100,
    };
    if let Some(path) = &target {
        let doc = json!({ "summary": summary, "basins": basins });
        let _lock = nmf_core::io::lock_dir(path.parent().expect("a file in --out"))?;
        write_pretty(path, &doc)?;
    }
    Ok(summary)
}

/// The path of a run's completion marker (the file it writes last) in `dir`; an error if
/// it exists, so a finished run is never overwritten.
fn unfinished(dir: &Path, marker: &str) -> Result<PathBuf> {
    let path = dir.join(marker);
    if path.exists() {
        invalid!(
            "{}: a finished run is there; choose another --out",
            dir.display()
        );
    }
    Ok(path)
}

/// The simulation bench of `object` (grasps, robot, limits) and the configuration's MPPI
/// controller, seeded with `seed`. The ground-truth grasps are the draw that `field`'s
/// dataset of the object `name` made (so its goals are among them), or for an object the
/// field was not trained on (or without a field) the configuration's seed's, which `nmf
/// generate` uses by default; never `seed`, which varies the
/// placements, the search and the noise, not what counts as a grasp of the object.
pub fn make_bench(
    config: &Config,
    object: nmf_core::Object,
    name: &str,
    seed: u64,
    field: Option<&ValueField>,
) -> Result<(Bench, Mppi)> {
    let grasp_seed = field
        .and_then(|f| f.grasp_seed(name))
        .unwrap_or(config.seed);
    let robot = crate::robot::load_robot(config, None, None)?;
    let gripper_link = robot.link_index(crate::robot::gripper_link_name(config));
    let bench = Bench::new(
        object,
        config.grasps.stable_pose,
        Gripper::franka(config.gripper.opening)?,
        &config.grasps.sampler(config.sdf, grasp_seed),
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

/// Reaching episodes (static or moving object): pose errors to the closest grasp over
/// time, collisions, joint-limit violations; steps.csv, episodes.json, curves.png,
/// timing.csv, timing.json and summary.json (last) in `request.out`.
pub fn reach(config: &Config, args: &ReachRequest) -> Result<ReachResult> {
    config.validate()?;
    if args.episodes == 0 {
        invalid!("--episodes must be at least 1");
    }
    let summary_path = unfinished(&args.out, "summary.json")?;
    if args.record && !cfg!(feature = "rerun") {
        invalid!("--record: {}", crate::NO_RERUN);
    }
    let seed = args.seed.unwrap_or(config.seed);
    let mut reach = config.reach.clone();
    if let Some(s) = args.steps {
        reach.steps = s;
    }
    reach.validate().map_err(|e| match args.steps {
        Some(s) if e.to_string().contains("reach.steps") => {
            Error::Invalid(format!("--steps = {s} is out of range 1 ..= 1000000"))
        }
        _ => e.into(),
    })?;
    let field = match (&args.model, args.oracle) {
        (Some(m), _) => Some(ValueField::load(m)?),
        (None, true) => None,
        (None, false) => invalid!("--model is needed (or --oracle)"),
    };
    let object_ref = match (&args.object, &field) {
        (None, None) => invalid!("--object is needed with --oracle and no --model"),
        (o, Some(f)) => ObjectRef::or_trained(o.as_ref(), f),
        (Some(o), None) => o.clone(),
    };
    let name = object_ref.name.clone();
    let object = nmf_core::Object::resolve(&name, object_ref.scale)?;
    let learned = field.as_ref().filter(|_| !args.oracle);
    let surface = match (learned, args.cloud) {
        (Some(f), CloudSource::Surface) => Some(f.embed_object(&object, seed)?),
        _ => None,
    };
    let (bench, mut mpc) = make_bench(config, object, &name, seed, field.as_ref())?;
    let mode = args.mode;
    // Created here, once the arguments are checked; locked while this run writes.
    let _lock = nmf_core::io::lock_dir(&args.out)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Error::io(&args.out, e))
        .context("cannot create the output directory")?;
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
        let viewed = match (learned, args.cloud) {
            (Some(f), CloudSource::Camera) => Some(embed_camera_view(
                f,
                &bench.object,
                &config.camera,
                &spec.object_pose,
                seed,
                i,
            )?),
            _ => None,
        };
        let controller = match viewed.as_ref().or(surface.as_ref()) {
            Some(e) => Controller::Learned(e),
            None => Controller::Oracle,
        };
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
    write_pretty(&args.out.join("timing.json"), &timing)?;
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
    write_pretty(&args.out.join("episodes.json"), &specs)?;
    let doc = json!({
        "object": name,
        "model": args.model,
        "controller": if args.oracle { "oracle" } else { "learned" },
        "mode": mode,
        "cloud": args.cloud,
        "camera": (args.cloud == CloudSource::Camera).then_some(&config.camera),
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
    write_pretty(&summary_path, &doc)?;
    Ok(ReachResult {
        object: name,
        oracle: args.oracle,
        mode,
        summary,
        timing,
        out: args.out.clone(),
    })
}

/// One object's trials of one grasp source.
struct SourceRun {
    object: String,
    source: &'static str,
    trials: Vec<GraspTrial>,
    summary: GraspSummary,
}

/// Grasp trials (the paper's success table): per trial the object at a random place, a
/// grasp from the learned cost and from the oracle, reached and tried in physics;
/// trials.json, table.md and table.json (last) in `request.out`.
pub fn grasp(config: &Config, args: &GraspRequest) -> Result<GraspTable> {
    config.validate()?;
    if args.trials == 0 {
        invalid!("--trials must be at least 1");
    }
    let table_path = unfinished(&args.out, "table.json")?;
    if !args.oracle && args.models.is_empty() {
        invalid!("--model is needed (or --oracle)");
    }
    if args.oracle && args.no_oracle {
        invalid!("--oracle and --no-oracle exclude each other");
    }
    let seed = args.seed.unwrap_or(config.seed);
    let mode = args.mode;
    let fields = if args.oracle {
        Vec::new()
    } else {
        args.models
            .iter()
            .map(|m| ValueField::load(m).map(|f| (m.clone(), f)))
            .collect::<Result<Vec<_>, _>>()?
    };
    // (name, scale) of every object.
    let mut objects: Vec<(String, f64)> = args
        .objects
        .iter()
        .map(|o| (o.name.clone(), o.scale))
        .collect();
    if objects.is_empty() {
        for (_, f) in &fields {
            objects.push(f.training_object());
        }
    }
    if objects.is_empty() {
        invalid!("--object is needed with --oracle");
    }
    if args.unseen && fields.len() != 1 {
        invalid!(
            "--unseen takes exactly one --model ({} given)",
            fields.len()
        );
    }
    let model_for = |name: &str| {
        fields
            .iter()
            .find(|(_, f)| f.description.datasets.iter().any(|d| d.object == name))
            .or(fields.first().filter(|_| args.unseen))
    };
    if !args.oracle
        && let Some((name, _)) = objects.iter().find(|(n, _)| model_for(n).is_none())
    {
        invalid!(
            "no --model was trained on {name} (models: {}; --unseen uses one model on \
             objects it was not trained on)",
            args.models
                .iter()
                .map(|m| m.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let sources = if args.oracle || args.no_oracle { 1 } else { 2 };
    // Created here, once the arguments are checked; locked while this run writes.
    let _lock = nmf_core::io::lock_dir(&args.out)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Error::io(&args.out, e))
        .context("cannot create the output directory")?;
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
        let model = model_for(name).map(|(_, f)| f);
        let (bench, mut mpc) = make_bench(config, object, name, seed, model)?;
        let learned = model.filter(|_| !args.oracle);
        let surface = match (learned, args.cloud) {
            (Some(f), CloudSource::Surface) => Some(f.embed_object(&bench.object, seed)?),
            _ => None,
        };
        // (label, the learned field or None for the oracle)
        let mut list = Vec::new();
        if !args.no_oracle {
            list.push(("oracle", None));
        }
        if learned.is_some() {
            list.push(("learned", learned));
        }
        for &(label, field) in &list {
            let mut trials = Vec::with_capacity(args.trials);
            for i in 0..args.trials {
                bar.set_message(format!("{name} {label} {}/{}", i + 1, args.trials));
                let viewed = match (field, args.cloud) {
                    (Some(f), CloudSource::Camera) => {
                        let pose =
                            bench.trial_object_pose(mode, &config.reach, &config.trial, seed, i)?;
                        Some(embed_camera_view(
                            f,
                            &bench.object,
                            &config.camera,
                            &pose,
                            seed,
                            i,
                        )?)
                    }
                    _ => None,
                };
                let source = match (field, viewed.as_ref().or(surface.as_ref())) {
                    (Some(_), Some(e)) => GraspSource::Learned(e),
                    _ => GraspSource::Oracle,
                };
                let t = bench.grasp_trial(
                    &physics,
                    &source,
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
    write_pretty(&args.out.join("trials.json"), &trials)?;
    let cell = |object: &str, source: &str| {
        runs.iter()
            .find(|r| r.object == object && r.source == source)
            .map(|r| &r.summary)
    };
    let rows = objects
        .iter()
        .map(|(name, _)| GraspRow {
            object: name.clone(),
            oracle: cell(name, "oracle").cloned(),
            learned: cell(name, "learned").cloned(),
        })
        .collect();
    let doc = GraspTable {
        models: args.models.clone(),
        seed,
        mode,
        cloud: args.cloud,
        camera: (args.cloud == CloudSource::Camera).then(|| config.camera.clone()),
        trial: config.trial.clone(),
        physics: config.physics.clone(),
        place_x: config.reach.place_x,
        place_y: config.reach.place_y,
        table: rows,
    };
    let table = doc.markdown();
    write_file(&args.out.join("table.md"), |w| {
        w.write_all(table.as_bytes())
    })?;
    // table.json last: its presence marks a complete run.
    write_pretty(&table_path, &doc)?;
    Ok(doc)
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

//! The dataset stage: trajectories planned, densified and labelled; shards merged.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nmf_core::{Gripper, Object};
use nmf_data::{DatasetSpec, Manifest, SceneConfig, Setup, Shard};
use serde::Serialize;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Context, Error, Result, invalid};

/// What `generate` makes; `None` takes the configuration's value.
#[derive(Clone, Debug)]
pub struct GenerateRequest {
    pub object: ObjectRef,
    /// Trajectory slots (`dataset.trajectories`).
    pub trajectories: Option<u64>,
    /// Output directory (created; a finished dataset there is never overwritten).
    pub out: PathBuf,
    /// The planner, in place of `planner.planner`; `Rrt` is the paper's setting, plain
    /// RRT with goal bias and no shortcutting.
    pub planner: Option<nmf_plan::PlannerKind>,
    /// Shard I of N of the same dataset; [`merge`] joins the shards.
    pub shard: Shard,
    /// Continue an interrupted run in `out` (same request and configuration).
    pub resume: bool,
    /// Worker threads (default: all cores). The output does not depend on it.
    pub threads: Option<usize>,
    /// Random seed (`seed`).
    pub seed: Option<u64>,
}

impl GenerateRequest {
    /// A whole dataset of `object` into `out`, everything else from the configuration.
    pub fn new(object: ObjectRef, out: impl Into<PathBuf>) -> GenerateRequest {
        GenerateRequest {
            object,
            trajectories: None,
            out: out.into(),
            planner: None,
            shard: Shard::WHOLE,
            resume: false,
            threads: None,
            seed: None,
        }
    }
}

/// A finished dataset (or shard) and the time it took.
#[derive(Clone, Debug, Serialize)]
pub struct GenerateResult {
    pub manifest: Manifest,
    pub seconds: f64,
}

/// Plans, densifies and labels the trajectories of a dataset of `request.object` and
/// writes them (Parquet files and a manifest) into `request.out`.
pub fn generate(config: &Config, args: &GenerateRequest) -> Result<GenerateResult> {
    config.validate()?;
    let started = Instant::now();
    let shard = args.shard;
    let seed = args.seed.unwrap_or(config.seed);
    let mut planner = config.planner.clone();
    if let Some(p) = args.planner {
        planner.planner = p;
        if p == nmf_plan::PlannerKind::Rrt {
            planner.shortcut_attempts = 0;
        }
    }
    let scene = SceneConfig {
        stable_pose: config.grasps.stable_pose,
        place: config.dataset.place,
        bounds: config.dataset.bounds,
        anchors: config.grasps.anchors,
    };
    let spec = DatasetSpec {
        object: args.object.name.clone(),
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
        config: serde_json::to_value(config).map_err(|e| Error::json(&args.out, e))?,
    };
    if spec.trajectories == 0 {
        invalid!("--trajectories must be at least 1");
    }
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = args.threads {
            if t == 0 {
                invalid!("--threads must be at least 1");
            }
            b = b.num_threads(t);
        }
        b.build()
            .map_err(|e| Error::Invalid(format!("cannot start the worker threads: {e}")))?
    };
    let object = args.object.load()?;
    let robot = crate::robot::load_robot(config, None, None)?;
    let gripper = Gripper::franka(config.gripper.opening)?;
    let grasps = config.grasps.sampler(config.sdf, seed);
    let holds = crate::grasps::anchor_test(&object, config, None)?;
    let (setup, notes) = pool
        .install(|| {
            Setup::new(
                object,
                &scene,
                gripper,
                &grasps,
                robot,
                config.ik.options(seed),
                &*holds,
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
        nmf_data::generate(&args.out, &setup, &spec, shard, args.resume, &|done| {
            bar.set_position(done);
            // What is left once every slot is done: the roadmap labels (whole runs).
            if done == mine && shard.count == 1 && spec.roadmap.neighbours > 0 {
                bar.set_message(format!("roadmap labels of {}", spec.object));
            }
        })
    });
    bar.finish_and_clear();
    let manifest = manifest?;
    Ok(GenerateResult {
        manifest,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The object meshes (`.obj`, `.stl`, `.dae`) directly in `dir`, by file name: the
/// members of a set that `nmf objects family` wrote.
pub fn meshes_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))
        .context("cannot list the object directory")?;
    let mut meshes = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if nmf_core::object::is_mesh_file(&path) {
            meshes.push(path);
        }
    }
    meshes.sort();
    if meshes.is_empty() {
        invalid!(
            "{}: no .obj, .stl or .dae mesh in the directory",
            dir.display()
        );
    }
    Ok(meshes)
}

/// One member of [`generate_each`]: its mesh, its dataset directory, and the run that
/// made it (None when a finished dataset was already there).
#[derive(Clone, Debug, Serialize)]
pub struct MemberResult {
    pub object: PathBuf,
    pub out: PathBuf,
    pub generated: Option<GenerateResult>,
}

/// A dataset of every mesh in the directory `args.object` (a family's set, see
/// [`meshes_in`]), each into `args.out/<file stem>/` with the request's other settings,
/// one after another (`started(i, n, mesh)` before each). A member whose dataset is
/// finished is kept as it is, so a rerun goes on with the next; one interrupted inside
/// needs `resume`, as a single dataset does. Each object is one whole dataset:
/// `args.shard` must be whole (on a cluster, give each job one member).
pub fn generate_each(
    config: &Config,
    args: &GenerateRequest,
    started: &mut dyn FnMut(usize, usize, &Path),
) -> Result<Vec<MemberResult>> {
    config.validate()?;
    if args.shard != Shard::WHOLE {
        invalid!(
            "--shard applies to one object; for a directory of objects on a cluster, give \
             each job one mesh"
        );
    }
    let dir = PathBuf::from(&args.object.name);
    let meshes = meshes_in(&dir)?;
    let mut results = Vec::with_capacity(meshes.len());
    for (i, mesh) in meshes.iter().enumerate() {
        let stem = mesh.file_stem().unwrap_or_default();
        let out = args.out.join(stem);
        started(i, meshes.len(), mesh);
        let generated = if out.join("manifest.json").exists() {
            let m = nmf_data::open(&out)?;
            let (trajectories, seed) = (
                args.trajectories.unwrap_or(config.dataset.trajectories),
                args.seed.unwrap_or(config.seed),
            );
            if (m.spec.trajectories, m.spec.seed) != (trajectories, seed) {
                invalid!(
                    "{}: holds a finished dataset of {} trajectories (seed {}), not the {} \
                     (seed {}) asked; choose another --out",
                    out.display(),
                    m.spec.trajectories,
                    m.spec.seed,
                    trajectories,
                    seed
                );
            }
            log::info!("{}: finished, kept", out.display());
            None
        } else {
            let request = GenerateRequest {
                object: ObjectRef::new(mesh.to_string_lossy(), args.object.scale),
                out: out.clone(),
                ..args.clone()
            };
            Some(
                generate(config, &request)
                    .with_context(|| format!("member {} of {}", i + 1, dir.display()))?,
            )
        };
        results.push(MemberResult {
            object: mesh.clone(),
            out,
            generated,
        });
    }
    Ok(results)
}

/// Joins the manifests of all shards in `dir` into its manifest.json, with the roadmap
/// labels over all their trajectories (the scene rebuilt from the configuration the
/// shards recorded).
pub fn merge(dir: &Path) -> Result<Manifest> {
    Ok(nmf_data::merge(dir, |spec| {
        let invalid =
            |e: &dyn std::fmt::Display| nmf_data::Error::Invalid(format!("{}: {e}", dir.display()));
        let config: Config =
            serde_json::from_value(spec.config.clone()).map_err(|e| invalid(&e))?;
        config
            .validate()
            .map_err(|e| invalid(&nmf_core::explain(&e)))?;
        let object = Object::resolve(&spec.object, spec.scale).map_err(|e| invalid(&e))?;
        let gripper = Gripper::franka(config.gripper.opening).map_err(|e| invalid(&e))?;
        nmf_data::place_scene(object, &spec.scene, gripper, &config.sdf)
    })?)
}

/// Writes a Rerun recording of the first `n` trajectories of a dataset (TCP positions in the object frame with their
/// labels) and its object.
#[cfg(feature = "rerun")]
pub fn record(dir: &Path, n: usize, path: &Path) -> Result<usize> {
    use nmf_data::files::{read_f32_column, read_i64_column};
    let manifest = nmf_data::open(dir)?;
    let object = Object::resolve(&manifest.spec.object, manifest.spec.scale)?;
    let Some(file) = manifest
        .files
        .keys()
        .find(|f| f.starts_with("trajectories-"))
    else {
        invalid!("{}: the manifest lists no trajectory file", dir.display());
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
pub fn record(_: &Path, _: usize, _: &Path) -> Result<usize> {
    invalid!("{}", crate::NO_RERUN)
}

//! The grasps stage: grasps on an object, its stable poses, and the anchor goal set.

use std::path::{Path, PathBuf};
use std::time::Instant;

use std::collections::BTreeMap;

use nmf_core::Gripper;
use nmf_grasp::{sample_grasps, stable_poses};
use rayon::prelude::*;
use serde_json::json;

use serde::Serialize;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Context, Error, Result, invalid};

/// What `grasps` works on; `None` takes the configuration's value.
#[derive(Clone, Debug)]
pub struct GraspsRequest {
    pub object: ObjectRef,
    /// Stable pose the object rests in (index, most likely first; `grasps.stable_pose`).
    pub stable_pose: Option<usize>,
    /// Anchor grasps K (`grasps.anchors`); 2K goals.
    pub anchors: Option<usize>,
    /// Random seed (`seed`).
    pub seed: Option<u64>,
    /// The JSON file written: grasps, stable poses, goals (and physics trials).
    pub out: PathBuf,
    /// Test every grasp in physics (the `[physics]` trial with the hand straight in from
    /// `trial.pregrasp`) and record each verdict.
    pub physics: bool,
}

/// What `grasps` found; the whole set is in the file.
#[derive(Clone, Debug, Serialize)]
pub struct GraspsResult {
    pub object: String,
    pub stable_pose: usize,
    pub stable_pose_probability: f64,
    pub stable_poses: usize,
    pub grasps: usize,
    pub anchors: usize,
    pub goals: usize,
    /// With `physics`: how many grasps held, and every outcome's count.
    pub physics_held: Option<usize>,
    pub physics_outcomes: Option<BTreeMap<String, usize>>,
    /// Whether the anchors were picked among the grasps that hold (`grasps.anchors_hold`).
    pub anchors_hold: bool,
    /// The perturbations each anchor also held at (`grasps.anchors_robust`).
    pub anchors_robust: usize,
    pub pregrasp: f64,
    pub seconds: f64,
    pub out: PathBuf,
}

/// Samples the antipodal grasps of an object in a stable pose, picks the anchor goals
/// the arm reaches at the dataset's place, and writes them all to `request.out`.
pub fn grasps(config: &Config, args: &GraspsRequest) -> Result<GraspsResult> {
    config.validate()?;
    let started = Instant::now();
    let object = args.object.load()?;
    let gripper = Gripper::franka(config.gripper.opening)?;
    let seed = args.seed.unwrap_or(config.seed);
    let k = args.anchors.unwrap_or(config.grasps.anchors);
    if k == 0 {
        invalid!("--anchors must be at least 1");
    }
    let poses = stable_poses(&object)?;
    let index = args.stable_pose.unwrap_or(config.grasps.stable_pose);
    let Some(rest) = poses.get(index) else {
        invalid!(
            "{}: stable pose {index} does not exist; it has {} (0 ..= {})",
            object.name(),
            poses.len(),
            poses.len().saturating_sub(1)
        );
    };
    let spinner = indicatif::ProgressBar::new_spinner()
        .with_message(format!("sampling grasps on {}", object.name()));
    spinner.enable_steady_tick(std::time::Duration::from_millis(120));
    let sampler = config.grasps.sampler(config.sdf, seed);
    let set = sample_grasps(&object, &rest.pose, &gripper, &sampler).with_context(|| {
        format!(
            "in stable pose {index} of {} (--stable-pose picks another)",
            poses.len()
        )
    });
    spinner.finish_and_clear();
    let mut set = set?;
    let trials = if args.physics {
        Some(physics_check(&object, &rest.pose, &mut set.grasps, config)?)
    } else {
        None
    };
    let held = trials
        .as_ref()
        .map(|t| t.iter().filter(|r| r.success).count());
    let outcomes = trials.as_deref().map(outcome_counts);
    // The goals a dataset of this object gets: anchors whose grasp and flip the arm
    // reaches at the dataset's place.
    let scene = nmf_data::SceneConfig {
        stable_pose: index,
        place: config.dataset.place,
        bounds: config.dataset.bounds,
        anchors: k,
    };
    let robot = crate::robot::load_robot(config, None, None)?;
    // With --physics every grasp already has its verdict: the anchors' test reads it
    // instead of running the trial at the grasp again.
    let verdicts = trials.as_ref().map(|_| {
        set.grasps
            .iter()
            .filter(|g| g.physics == Some(true))
            .map(|g| g.pose)
            .collect()
    });
    let holds = anchor_test(&object, config, verdicts)?;
    let reachable = nmf_data::reachable_goals(
        &object,
        &rest.pose,
        &set,
        &scene,
        &gripper,
        &config.sdf,
        &robot,
        &config.ik.options(seed),
        &*holds,
    )?;
    if let Some(s) = &reachable.shortfall {
        log::warn!("{s}");
    }
    let goals = reachable.goals;
    let anchors = goals.len() / 2;
    let seconds = started.elapsed().as_secs_f64();
    let stable_list: Vec<_> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| json!({ "index": i, "probability": p.probability, "normal": p.normal }))
        .collect();
    let document = json!({
        "object": {
            "name": object.name(),
            "size": <[f64; 3]>::from(object.extents()),
            "center_of_mass": <[f64; 3]>::from(object.center_of_mass().coords),
        },
        "gripper": { "opening": gripper.opening() },
        "seed": seed,
        "config": config.grasps,
        "frames": "grasp and goal poses: gripper frame in the object frame (row-major 4×4); stable_pose.pose: object frame in the world",
        "stable_pose": { "index": index, "probability": rest.probability, "normal": rest.normal, "pose": nmf_core::se3::pose_to_matrix(&rest.pose) },
        "stable_poses": stable_list,
        "counts": {
            "contact_pairs": set.contact_pairs,
            "too_wide": set.too_wide,
            "outside_friction_cone": set.outside_friction_cone,
            "candidates": set.candidates,
            "object_collisions": set.object_collisions,
            "table_collisions": set.table_collisions,
            "grasps": set.grasps.len(),
            "anchors": anchors,
            "goals": goals.len(),
            "physics_held": held,
            "physics_outcomes": outcomes,
        },
        "grasps": set.grasps,
        "goals": goals,
        "physics_trials": trials,
    });
    write_json(&args.out, &document)?;
    Ok(GraspsResult {
        object: object.name().to_string(),
        stable_pose: index,
        stable_pose_probability: rest.probability,
        stable_poses: poses.len(),
        grasps: set.grasps.len(),
        anchors,
        goals: goals.len(),
        physics_held: held,
        physics_outcomes: outcomes,
        anchors_hold: config.grasps.anchors_hold,
        anchors_robust: config.grasps.anchors_robust,
        pregrasp: config.trial.pregrasp,
        seconds,
        out: args.out.clone(),
    })
}

/// The seed of the anchors' perturbations (`[grasps] anchors_robust`).
const ROBUST_SEED: u64 = 0x726f_6275_7374;

/// A test of an anchor's grasp: its pose in the object frame, the object's rest pose.
pub type AnchorTest = Box<dyn Fn(&nmf_core::Pose, &nmf_core::Pose) -> bool + Send + Sync>;

/// The anchors' grasp test of `[grasps] anchors_hold`: the physics trial of
/// `nmf grasps --physics` (the hand straight in from `trial.pregrasp`) at the grasp and at
/// `[grasps] anchors_robust` perturbations of it; with it off, every grasp passes.
/// `held`, when given, lists the grasps already known to hold, so that the trial at the
/// grasp itself is not run again.
pub fn anchor_test(
    object: &nmf_core::Object,
    config: &Config,
    held: Option<Vec<nmf_core::Pose>>,
) -> Result<AnchorTest> {
    if !config.grasps.anchors_hold {
        return Ok(Box::new(|_, _| true));
    }
    let physics = nmf_sim::PhysicsObject::new(object)?;
    let (pregrasp, settings) = (config.trial.pregrasp, config.physics.clone());
    // The same perturbations for every grasp (gripper frame), from a fixed stream.
    let trial = nmf_sim::GraspTrialConfig {
        perturbations: config.grasps.anchors_robust,
        ..config.trial.clone()
    };
    let moves: Vec<nmf_core::Pose> = trial
        .perturbation_directions(ROBUST_SEED)
        .iter()
        .map(|(t, axis)| trial.perturbation_move(t, axis))
        .collect();
    Ok(Box::new(move |grasp, rest| {
        let holds =
            |g: &nmf_core::Pose| physics.straight_trial(g, rest, pregrasp, &settings).success;
        let exact = match &held {
            Some(held) => held.contains(grasp),
            None => holds(grasp),
        };
        // The perturbed trials are independent, so they run on all threads; `all` gives
        // the same answer in any order.
        exact && moves.par_iter().all(|m| holds(&(grasp * m)))
    }))
}

/// Runs the physics trial of every grasp (the object resting in `rest` at the world
/// origin; the hand straight in from the pre-grasp) in parallel; records each verdict in
/// the grasp and returns the trials in the grasps' order.
fn physics_check(
    object: &nmf_core::Object,
    rest: &nmf_core::Pose,
    grasps: &mut [nmf_grasp::Grasp],
    config: &Config,
) -> Result<Vec<nmf_sim::TrialResult>> {
    let physics = nmf_sim::PhysicsObject::new(object)?;
    let bar = indicatif::ProgressBar::new(grasps.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "physics trials [{elapsed_precise}] {wide_bar} {pos}/{len} grasps (ETA {eta})",
        )
        .expect("valid template"),
    );
    let trials: Vec<nmf_sim::TrialResult> = grasps
        .par_iter_mut()
        .map(|g| {
            let r = physics.straight_trial(&g.pose, rest, config.trial.pregrasp, &config.physics);
            g.physics = Some(r.success);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    Ok(trials)
}

/// How many trials ended in each outcome, by name.
fn outcome_counts(trials: &[nmf_sim::TrialResult]) -> BTreeMap<String, usize> {
    nmf_sim::Outcome::ALL
        .iter()
        .map(|o| {
            let n = trials.iter().filter(|t| t.outcome == *o).count();
            (o.name().to_string(), n)
        })
        .collect()
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string(value).map_err(|e| Error::json(path, e))?;
    nmf_core::io::write_atomically(path, |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

//! Datasets of Neural Motion Fields (`nmf`): grasp-reaching trajectories labelled with
//! their remaining path length, and poses labelled with gripper–object collision.
//!
//! A dataset is a directory: `manifest.json` (the specification and configuration, the
//! goal poses, counts, and the SHA-256 of every file) and Parquet files in chunks of
//! trajectory slots (columns in [`files`]). Slot `k` draws from its own seeded stream:
//! up to `retries` attempts (a random goal, a start near it, plans to the goals nearest
//! the start, densification of the shortest plan that densifies)
//! until one is accepted, then its collision samples and its near-goal trajectories
//! ([`NearGoalConfig`], from a stream of their own). Once every chunk is written, the
//! roadmap labels (module `roadmap`) join all trajectories and rewrite the labels. So
//! the output is the same for a seed whatever the number of threads; a shard (`chunk % N == I`) writes exactly the
//! chunks of the whole run, and [`merge`] joins shard manifests into the manifest the
//! whole run writes; and a killed run resumes from its last complete chunk.

pub mod files;
mod labels;
mod roadmap;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nmf_core::check::{self, OutOfRange};
use nmf_core::se3::{pose_to_matrix, pose_to_vec9};
use nmf_core::{CollisionChecker, Gripper, Pose};
use nmf_plan::{
    DensifyConfig, DensifyFailure, PlannerConfig, Scene, StartConfig, densify, plan, sample_start,
};
use nmf_robot::{IkOptions, Robot};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use labels::{CollisionLabelConfig, NearGoalConfig, Source};
pub use roadmap::{RoadmapConfig, RoadmapStats};

use files::{CollisionColumns, TrajectoryColumns};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A dataset file cannot be read or written, or is not what it should be.
    #[error("{0}")]
    File(String),
    /// The request is inconsistent (shard, resume with another configuration, …).
    #[error("{0}")]
    Invalid(String),
    /// A configuration value is out of its range.
    #[error(transparent)]
    Config(#[from] nmf_core::check::OutOfRange),
    /// A file, mesh or grid error of nmf-core (an output directory another run holds,
    /// a write that failed, …), kept as the cause.
    #[error(transparent)]
    Core(#[from] nmf_core::Error),
    /// The grasps or stable poses of the object cannot be found.
    #[error(transparent)]
    Grasp(#[from] nmf_grasp::Error),
    /// A dataset file cannot be read or written (the parquet crate's error, kept).
    #[error("{}: {source}", path.display())]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// A file cannot be opened, read or written (the I/O error, kept).
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What to generate; recorded in the manifest and fingerprinted for `--resume`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetSpec {
    /// A built-in object's name or a mesh path, as given to `nmf generate`.
    pub object: String,
    /// The factor the mesh's coordinates were multiplied by.
    #[serde(default = "unit_scale")]
    pub scale: f64,
    pub seed: u64,
    /// Trajectory slots; each yields one trajectory unless all its attempts fail.
    pub trajectories: u64,
    /// Attempts per slot.
    pub retries: usize,
    /// Slots per Parquet file.
    pub chunk: u64,
    pub scene: SceneConfig,
    pub planner: PlannerConfig,
    pub start: StartConfig,
    pub densify: DensifyConfig,
    pub collision: CollisionLabelConfig,
    /// Roadmap labels; datasets made before them read as off.
    #[serde(default = "RoadmapConfig::off")]
    pub roadmap: RoadmapConfig,
    /// Near-goal trajectories; datasets made before them read as none.
    #[serde(default = "NearGoalConfig::off")]
    pub near_goal: NearGoalConfig,
    /// The full configuration the dataset was made with (for the record).
    pub config: serde_json::Value,
}

impl DatasetSpec {
    /// Checks every value of the specification and of its sections ([`generate`] calls
    /// it, so a library caller gets the command line's error).
    pub fn validate(&self) -> Result<(), OutOfRange> {
        check::real("scale", self.scale, |v| v > 0.0, "(0, inf)")?;
        check::holds(
            (1..=1_000_000_000).contains(&self.trajectories),
            "dataset.trajectories",
            self.trajectories,
            "1 ..= 1000000000",
        )?;
        check::count("dataset.retries", self.retries, 1, 1_000_000)?;
        check::holds(
            (1..=10_000_000).contains(&self.chunk),
            "dataset.chunk",
            self.chunk,
            "1 ..= 10000000",
        )?;
        self.scene.validate()?;
        self.planner.validate()?;
        self.start.validate()?;
        self.densify.validate()?;
        self.collision.validate()?;
        self.roadmap.validate()?;
        self.near_goal.validate()
    }
}

fn unit_scale() -> f64 {
    1.0
}

/// The scene and goals the trajectories are planned in.
pub struct Setup {
    pub scene: Scene,
    pub robot: Robot,
    pub ik: IkOptions,
    /// Goal poses in the world frame, their arm configurations, and their poses in the
    /// object frame.
    pub goals_world: Vec<Pose>,
    pub goal_qs: Vec<Vec<f64>>,
    pub goals_object: Vec<Pose>,
    /// What each goal is: an anchor or a flip, of which anchor.
    pub goal_records: Vec<GoalRecord>,
}

/// A goal's kind and anchor, as the manifest records them.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GoalRecord {
    pub kind: nmf_grasp::GoalKind,
    pub anchor: usize,
    /// The anchor's grasp, by index into the grasp set the dataset sampled.
    pub grasp: usize,
}

/// Where the object stands and which goals the trajectories end at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Stable pose of the object (index, most likely first).
    pub stable_pose: usize,
    /// Where on the table (world x, y) the object's centre of mass stands, in front of
    /// the robot at the origin.
    pub place: [f64; 2],
    /// Bounds of the gripper's TCP (world frame): `[min, max]`.
    pub bounds: [[f64; 3]; 2],
    /// Anchor grasps; the goals are the anchors and their flips that do not collide.
    pub anchors: usize,
}

impl SceneConfig {
    /// Checks every value's range; keys as the configuration file writes them.
    pub fn validate(&self) -> Result<(), OutOfRange> {
        let [lo, hi] = self.bounds;
        check::holds(
            lo.iter().chain(&hi).all(|v| v.is_finite()) && (0..3).all(|k| lo[k] < hi[k]),
            "dataset.bounds",
            self.bounds,
            "two finite corners, the first below the second on every axis",
        )?;
        check::holds(
            self.place.iter().all(|v| v.is_finite()),
            "dataset.place",
            self.place,
            "a finite position",
        )?;
        check::count("grasps.anchors", self.anchors, 1, 100_000)?;
        check::count("grasps.stable_pose", self.stable_pose, 0, 10_000)
    }
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            stable_pose: 0,
            place: [0.5, 0.0],
            bounds: [[0.2, -0.35, 0.0], [0.8, 0.35, 0.6]],
            anchors: 16,
        }
    }
}

impl Setup {
    /// The object in its stable pose at its place, grasps and the goals of
    /// [`reachable_goals`] (a shortfall of anchors is said in the returned message list;
    /// none at all is an error); `holds` as there.
    pub fn new(
        object: nmf_core::Object,
        scene: &SceneConfig,
        gripper: Gripper,
        grasps: &nmf_grasp::GraspConfig,
        robot: Robot,
        ik: IkOptions,
        holds: &(dyn Fn(&Pose, &Pose) -> bool + Sync),
    ) -> Result<(Setup, Vec<String>)> {
        scene.validate()?;
        ik.validate()?;
        let rest = rest_pose(&object, scene)?;
        let place = placement(&rest, scene);
        let set = nmf_grasp::sample_grasps(&object, &rest, &gripper, grasps)?;
        let ReachableGoals {
            goals,
            configurations: goal_qs,
            shortfall,
            scene,
        } = reachable_goals(
            &object,
            &rest,
            &set,
            scene,
            &gripper,
            &grasps.sdf,
            &robot,
            &ik,
            holds,
        )?;
        let notes = shortfall.into_iter().collect();
        let goals_object: Vec<Pose> = goals.iter().map(|g| g.pose).collect();
        let goals_world = goals_object.iter().map(|g| place * g).collect();
        let goal_records = goals
            .iter()
            .map(|g| GoalRecord {
                kind: g.kind,
                anchor: g.anchor,
                grasp: g.grasp,
            })
            .collect();
        Ok((
            Setup {
                scene,
                robot,
                ik,
                goals_world,
                goal_qs,
                goals_object,
                goal_records,
            },
            notes,
        ))
    }
}

/// A dataset's goals (see [`reachable_goals`]).
pub struct ReachableGoals {
    pub goals: Vec<nmf_grasp::Goal>,
    /// Each goal's arm configuration.
    pub configurations: Vec<Vec<f64>>,
    /// Says so when fewer anchors than asked for qualify.
    pub shortfall: Option<String>,
    /// The planning scene they were checked in: the object at its place.
    pub scene: Scene,
}

/// A dataset's goals: `scene.anchors` anchor grasps of `set` and their flips
/// ([`nmf_grasp::anchor_grasps`]), every one free of the object and the table and
/// reachable by `robot` (an IK solution from home with the arm clear of itself, the table
/// and the object, [`nmf_plan::goal_configuration`]) with the object in its stable pose
/// `rest` at `scene.place` (its distance field on `sdf`'s grid), and whose anchor grasp
/// `holds` accepts (its pose in the object frame, `rest`: the caller's grasp test, such
/// as the binary's physics trial; asked last and once per grasp); and each goal's arm
/// configuration. An error when no grasp qualifies.
#[allow(clippy::too_many_arguments)]
pub fn reachable_goals(
    object: &nmf_core::Object,
    rest: &Pose,
    set: &nmf_grasp::GraspSet,
    scene: &SceneConfig,
    gripper: &Gripper,
    sdf: &nmf_core::distance::GridSpec,
    robot: &Robot,
    ik: &IkOptions,
    holds: &(dyn Fn(&Pose, &Pose) -> bool + Sync),
) -> Result<ReachableGoals> {
    let place = placement(rest, scene);
    let planning = Scene::new(object.clone(), place, gripper.clone(), sdf, scene.bounds)?;
    let checker = CollisionChecker::new(gripper.clone());
    // The IK solutions found while the anchors are picked, kept for the goals.
    let solved: std::sync::Mutex<Vec<(Pose, Vec<f64>)>> = Default::default();
    let goals = nmf_grasp::anchor_grasps(
        set,
        scene.anchors,
        object,
        rest,
        &checker,
        |p| match nmf_plan::goal_configuration(&(place * p), &planning, robot, ik) {
            Some(q) => {
                solved.lock().expect("no IK solve panics").push((*p, q));
                true
            }
            None => false,
        },
        holds,
    );
    if goals.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: none of its {} grasps in stable pose {} is free of the table with its flip, \
             within the arm's reach at the place ({}, {}) and accepted by the grasp test",
            object.name(),
            set.grasps.len(),
            scene.stable_pose,
            scene.place[0],
            scene.place[1]
        )));
    }
    let solved = solved.into_inner().expect("no IK solve panics");
    let configurations = goals
        .iter()
        .map(|g| {
            solved
                .iter()
                .find(|(p, _)| *p == g.pose)
                .map(|(_, q)| q.clone())
                .expect("every goal was admitted with its IK solution")
        })
        .collect();
    let anchors = goals.len() / 2;
    let shortfall = (anchors < scene.anchors).then(|| {
        format!(
            "only {anchors} of the {} anchors asked for: of {} grasps, no more have both the \
             grasp and its flip free and within the arm's reach, and pass the grasp test",
            scene.anchors,
            set.grasps.len()
        )
    });
    Ok(ReachableGoals {
        goals,
        configurations,
        shortfall,
        scene: planning,
    })
}

/// The table top z = TABLE_HEIGHT (world) in the frame of an object at `place`: normal
/// and offset `[n, d]` with n·x = d.
fn table_plane(place: &Pose) -> [f64; 4] {
    let n = place.rotation.inverse() * nalgebra::Vector3::z();
    let d = nmf_core::TABLE_HEIGHT - place.translation.vector.z;
    [n.x, n.y, n.z, d]
}

/// Where the object stands: its stable pose `rest` moved to its place on the table.
fn placement(rest: &Pose, scene: &SceneConfig) -> Pose {
    nalgebra::Isometry3::translation(scene.place[0], scene.place[1], 0.0) * rest
}

/// The planning scene of [`Setup::new`] without its grasps and goals (what [`merge`]
/// needs for the roadmap labels).
pub fn place_scene(
    object: nmf_core::Object,
    scene: &SceneConfig,
    gripper: Gripper,
    sdf: &nmf_core::distance::GridSpec,
) -> Result<Scene> {
    let place = placement(&rest_pose(&object, scene)?, scene);
    Ok(Scene::new(object, place, gripper, sdf, scene.bounds)?)
}

/// The object's stable pose `scene.stable_pose` (most likely first).
fn rest_pose(object: &nmf_core::Object, scene: &SceneConfig) -> Result<Pose> {
    Ok(nmf_grasp::stable_pose(object, scene.stable_pose)?.pose)
}

/// Shard `index` of `count` (`0 ≤ index < count`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N`.
    pub fn parse(text: &str) -> Result<Shard> {
        let bad = || Error::Invalid(format!("--shard {text:?}: expected I/N with 0 <= I < N"));
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    fn manifest_name(&self) -> String {
        if self.count == 1 {
            "manifest.json".into()
        } else {
            format!("manifest.shard-{}-of-{}.json", self.index, self.count)
        }
    }

    fn progress_name(&self) -> String {
        format!("progress.shard-{}-of-{}.json", self.index, self.count)
    }
}

/// Counts of what generation tried, kept and dropped.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub slots: u64,
    pub accepted: u64,
    /// Slots none of whose attempts was accepted.
    pub failed_slots: u64,
    pub attempts: u64,
    pub no_start: u64,
    pub plan_failed: u64,
    /// Plans that failed, and plans rejected after planning: IK failures, IK branch
    /// jumps, collisions at the dense waypoints and between them; and dropped: start path
    /// length above φ. Counted per plan (an attempt plans to `start.goals` goals).
    pub ik_failed: u64,
    pub ik_jump: u64,
    pub collision: u64,
    #[serde(default)]
    pub motion_collision: u64,
    pub dropped_too_long: u64,
    pub waypoints: u64,
    pub collision_samples: u64,
    pub collision_positive: u64,
    /// Accepted trajectories ending at each goal, by goal index.
    #[serde(default)]
    pub per_goal: Vec<u64>,
    /// Near-goal trajectories written, their waypoints, and those given up after
    /// `near_goal.attempts` draws (not counted in `accepted` or `waypoints`).
    #[serde(default)]
    pub near_goal: u64,
    #[serde(default)]
    pub near_goal_waypoints: u64,
    #[serde(default)]
    pub near_goal_failed: u64,
}

impl Counts {
    fn add(&mut self, o: &Counts) {
        let Counts {
            slots,
            accepted,
            failed_slots,
            attempts,
            no_start,
            plan_failed,
            ik_failed,
            ik_jump,
            collision,
            motion_collision,
            dropped_too_long,
            waypoints,
            collision_samples,
            collision_positive,
            per_goal,
            near_goal,
            near_goal_waypoints,
            near_goal_failed,
        } = o;
        self.slots += slots;
        self.accepted += accepted;
        self.failed_slots += failed_slots;
        self.attempts += attempts;
        self.no_start += no_start;
        self.plan_failed += plan_failed;
        self.ik_failed += ik_failed;
        self.ik_jump += ik_jump;
        self.collision += collision;
        self.motion_collision += motion_collision;
        self.dropped_too_long += dropped_too_long;
        self.waypoints += waypoints;
        self.collision_samples += collision_samples;
        self.collision_positive += collision_positive;
        self.near_goal += near_goal;
        self.near_goal_waypoints += near_goal_waypoints;
        self.near_goal_failed += near_goal_failed;
        if self.per_goal.len() < per_goal.len() {
            self.per_goal.resize(per_goal.len(), 0);
        }
        for (a, b) in self.per_goal.iter_mut().zip(per_goal) {
            *a += b;
        }
    }
}

/// A file of the dataset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    pub chunk: u64,
    pub rows: u64,
    pub sha256: String,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub fingerprint: String,
    pub spec: DatasetSpec,
    /// Goal poses (gripper frame in the object frame, row-major 4×4), by goal index.
    pub goals: Vec<[[f64; 4]; 4]>,
    /// Each goal's kind and anchor, by goal index (empty in datasets made before them).
    #[serde(default)]
    pub goal_records: Vec<GoalRecord>,
    /// The table's plane in the object frame: a unit normal n (up, away from the table)
    /// and offset d, the table being n·x = d (absent in datasets made before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table_plane: Option<[f64; 4]>,
    /// The shard this manifest covers; absent for a whole dataset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    pub counts: Counts,
    /// Counts per chunk, so shards and resumed runs add up exactly.
    pub chunks: BTreeMap<u64, Counts>,
    pub files: BTreeMap<String, FileEntry>,
    /// What the roadmap did to the labels (a whole dataset with the roadmap on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roadmap: Option<RoadmapStats>,
}

impl Manifest {
    /// An object pose in the world that puts the table where the dataset had it (the
    /// plane z = TABLE_HEIGHT), from `table_plane`: the dataset's placement up to a turn
    /// about the vertical and a shift along the table. None for datasets made before
    /// table planes were recorded.
    pub fn pose_on_table(&self) -> Option<Pose> {
        let [nx, ny, nz, d] = self.table_plane?;
        let up = nalgebra::UnitQuaternion::rotation_between(
            &nalgebra::Vector3::new(nx, ny, nz),
            &nalgebra::Vector3::z(),
        )
        .unwrap_or_else(|| {
            nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::PI,
            )
        });
        Some(nalgebra::Translation3::new(0.0, 0.0, nmf_core::TABLE_HEIGHT - d) * up)
    }
}

const FORMAT: &str = "nmf-dataset/1";

fn fingerprint(spec: &DatasetSpec, goals: &[[[f64; 4]; 4]]) -> String {
    let text = serde_json::to_string(&(spec, goals)).expect("serialisable");
    files::sha256_hex(text.as_bytes())
}

struct Slot {
    trajectory: Option<(usize, nmf_plan::Trajectory)>,
    /// Near-goal trajectories: id, goal, trajectory.
    near_goal: Vec<(u64, usize, nmf_plan::Trajectory)>,
    samples: Vec<(Pose, bool, Source)>,
    counts: Counts,
}

fn run_slot(k: u64, setup: &Setup, spec: &DatasetSpec, checker: &CollisionChecker) -> Slot {
    let mut rng =
        ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(spec.seed ^ nmf_core::seed::mix(k)));
    let mut counts = Counts {
        slots: 1,
        ..Default::default()
    };
    let mut trajectory = None;
    let mut last_goal = 0;
    for _ in 0..spec.retries {
        counts.attempts += 1;
        let g = rng.random_range(0..setup.goals_world.len());
        last_goal = g;
        let Some(start) = sample_start(&setup.goals_world[g], &setup.scene, &spec.start, &mut rng)
        else {
            counts.no_start += 1;
            continue;
        };
        // Plan to the `start.goals` goals nearest the start; densify the shortest plan,
        // or the next shortest when that fails: the label becomes the length to the
        // nearest goal the arm can follow a path to. (Densification, the expensive
        // part, usually runs once.)
        let mut plans = Vec::new();
        for goal in nearest_goals(&start, &setup.goals_world, spec.start.goals) {
            match plan(
                &start,
                &setup.goals_world[goal],
                &setup.scene,
                &spec.planner,
                &mut rng,
            ) {
                Ok(path) => plans.push((nmf_core::path_length(&path.poses), goal, path)),
                Err(_) => counts.plan_failed += 1,
            }
        }
        plans.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut best = None;
        for (_, goal, path) in plans {
            match densify(
                &path.poses,
                &setup.goal_qs[goal],
                &setup.scene,
                &setup.robot,
                &setup.ik,
                &spec.densify,
            ) {
                Ok(t) => {
                    best = Some((goal, t));
                    break;
                }
                Err(DensifyFailure::Ik(_)) => counts.ik_failed += 1,
                Err(DensifyFailure::Jump(_)) => counts.ik_jump += 1,
                Err(DensifyFailure::Collision(_)) => counts.collision += 1,
                Err(DensifyFailure::MotionCollision(_)) => counts.motion_collision += 1,
                Err(DensifyFailure::TooLong(_)) => counts.dropped_too_long += 1,
                // `generate` validated the specification before the first slot.
                Err(DensifyFailure::Config(_)) => {}
            }
        }
        if let Some((goal, t)) = best {
            counts.accepted += 1;
            counts.per_goal = vec![0; setup.goals_world.len()];
            counts.per_goal[goal] = 1;
            counts.waypoints += t.poses.len() as u64;
            trajectory = Some((goal, t));
            break;
        }
    }
    if trajectory.is_none() {
        counts.failed_slots += 1;
    }
    let (waypoints, g) = match &trajectory {
        Some((g, t)) => (t.poses.as_slice(), *g),
        None => (&[][..], last_goal),
    };
    let mut samples = labels::collision_samples(
        setup.scene.object(),
        setup.scene.grid(),
        checker,
        waypoints,
        &setup.goals_object[g],
        &spec.collision,
        &mut rng,
    );
    let near_goal = near_goal_trajectories(k, setup, spec, &mut counts);
    if spec.near_goal.collision_labels {
        for (_, _, t) in &near_goal {
            let start = t.poses[0];
            let collides = checker.collides(setup.scene.object(), setup.scene.grid(), &start);
            samples.push((start, collides, Source::NearGoal));
        }
    }
    counts.collision_samples += samples.len() as u64;
    counts.collision_positive += samples.iter().filter(|s| s.1).count() as u64;
    Slot {
        trajectory,
        near_goal,
        samples,
        counts,
    }
}

/// Salt of the near-goal draws' stream, so that adding them leaves a seed's planned
/// trajectories and collision samples as they were.
const NEAR_GOAL_SALT: u64 = 0x6e65_6172_5f67_6f61;

/// Slot `k`'s near-goal trajectories (see [`NearGoalConfig`]): from a pose drawn around
/// the goal whose turn it is, densified straight to it (IK from the goal's arm
/// configuration, every dense waypoint and the motion between them checked as for any
/// trajectory). Their ids follow the slots': `trajectories + k · per_trajectory + j`.
fn near_goal_trajectories(
    k: u64,
    setup: &Setup,
    spec: &DatasetSpec,
    counts: &mut Counts,
) -> Vec<(u64, usize, nmf_plan::Trajectory)> {
    let c = &spec.near_goal;
    let per = c.per_trajectory as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(
        spec.seed ^ nmf_core::seed::mix(k) ^ NEAR_GOAL_SALT,
    ));
    let mut out = Vec::new();
    for j in 0..per {
        let turn = k * per + j;
        let goal = (turn % setup.goals_world.len() as u64) as usize;
        let target = &setup.goals_world[goal];
        let found = (0..c.attempts).find_map(|_| {
            let start =
                labels::perturb_tcp(target, c.translation_sigma, c.rotation_sigma, &mut rng);
            densify(
                &[start, *target],
                &setup.goal_qs[goal],
                &setup.scene,
                &setup.robot,
                &setup.ik,
                &spec.densify,
            )
            .ok()
        });
        match found {
            Some(t) => {
                counts.near_goal += 1;
                counts.near_goal_waypoints += t.poses.len() as u64;
                out.push((spec.trajectories + turn, goal, t));
            }
            None => counts.near_goal_failed += 1,
        }
    }
    out
}

/// Indices of the `n` goals nearest `start` by mean keypoint distance, nearest first
/// (ties by index, so the order is deterministic).
fn nearest_goals(start: &Pose, goals: &[Pose], n: usize) -> Vec<usize> {
    let mut by_distance: Vec<(f64, usize)> = goals
        .iter()
        .enumerate()
        .map(|(i, g)| (nmf_core::path::step_length(start, g), i))
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    by_distance.into_iter().take(n).map(|(_, i)| i).collect()
}

fn push_pose(cols: &mut [Vec<f32>; 9], p: &Pose) {
    for (c, v) in cols.iter_mut().zip(pose_to_vec9(p)) {
        c.push(v as f32);
    }
}

fn write_chunk(
    dir: &Path,
    c: u64,
    first: u64,
    slots: &[Slot],
) -> Result<(BTreeMap<String, FileEntry>, Counts)> {
    let mut t = TrajectoryColumns::default();
    let mut col = CollisionColumns::default();
    let mut counts = Counts::default();
    let mut push = |id: u64, g: usize, traj: &nmf_plan::Trajectory| {
        for (w, (p, v)) in traj.poses.iter().zip(&traj.remaining).enumerate() {
            t.trajectory.push(id as i64);
            t.waypoint.push(w as i32);
            t.goal.push(g as i32);
            push_pose(&mut t.pose, p);
            t.path_length.push(*v as f32);
            t.trajectory_length.push(*v as f32);
        }
    };
    // The planned trajectories first, then the near-goal ones, each in id order.
    for (i, s) in slots.iter().enumerate() {
        if let Some((g, traj)) = &s.trajectory {
            push(first + i as u64, *g, traj);
        }
    }
    for s in slots {
        for (id, g, traj) in &s.near_goal {
            push(*id, *g, traj);
        }
    }
    for s in slots {
        counts.add(&s.counts);
        for (p, label, source) in &s.samples {
            push_pose(&mut col.pose, p);
            col.collides.push(*label);
            col.source.push(*source as i32);
        }
    }
    let mut out = BTreeMap::new();
    let names = [
        format!("trajectories-{c:05}.parquet"),
        format!("collisions-{c:05}.parquet"),
    ];
    files::write_trajectories(&dir.join(&names[0]), &t)?;
    files::write_collisions(&dir.join(&names[1]), &col)?;
    for (name, rows) in names.iter().zip([t.trajectory.len(), col.collides.len()]) {
        let sha256 = files::sha256(&dir.join(name))?;
        out.insert(
            name.clone(),
            FileEntry {
                chunk: c,
                rows: rows as u64,
                sha256,
            },
        );
    }
    Ok((out, counts))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).expect("serialisable");
    Ok(nmf_core::io::write_atomically(path, |w| {
        w.write_all(text.as_bytes())
    })?)
}

/// Generates (shard `shard` of) the dataset into `dir`. With `resume`, chunks recorded
/// as complete in the progress file (same specification, matching checksums) are kept.
/// `progress` is told the number of slots done so far.
pub fn generate(
    dir: &Path,
    setup: &Setup,
    spec: &DatasetSpec,
    shard: Shard,
    resume: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Manifest> {
    if setup.goals_world.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no reachable goal pose",
            spec.object
        )));
    }
    spec.validate()?;
    let _lock = match shard.count {
        1 => nmf_core::io::lock_dir(dir)?,
        n => nmf_core::io::lock_dir_part(dir, &format!("shard-{}-of-{n}", shard.index))?,
    };
    let goals: Vec<_> = setup.goals_object.iter().map(pose_to_matrix).collect();
    let fp = fingerprint(spec, &goals);
    let manifest_path = dir.join(shard.manifest_name());
    let progress_path = dir.join(shard.progress_name());
    if manifest_path.exists() && !resume {
        return Err(Error::Invalid(format!(
            "{} exists: this dataset is complete; choose another directory (nothing was overwritten)",
            manifest_path.display()
        )));
    }
    let mut manifest = Manifest {
        format: FORMAT.into(),
        fingerprint: fp.clone(),
        spec: spec.clone(),
        goals,
        goal_records: setup.goal_records.clone(),
        table_plane: Some(table_plane(setup.scene.object_pose())),
        shard: (shard.count > 1).then_some(shard),
        counts: Counts::default(),
        chunks: BTreeMap::new(),
        files: BTreeMap::new(),
        roadmap: None,
    };
    if resume {
        let previous = [&manifest_path, &progress_path]
            .into_iter()
            .find(|p| p.exists());
        if let Some(path) = previous {
            let old = read_manifest(path)?;
            if old.fingerprint != fp {
                return Err(Error::Invalid(format!(
                    "{}: the dataset there was made with another specification, object or goals; resume it with the same command, or use another directory",
                    path.display()
                )));
            }
            // Keep the chunks whose two files are intact.
            for (&c, counts) in &old.chunks {
                let entries: Vec<_> = old.files.iter().filter(|(_, e)| e.chunk == c).collect();
                let intact = entries.len() == 2
                    && entries.iter().all(|(name, e)| {
                        files::sha256(&dir.join(name)).is_ok_and(|h| h == e.sha256)
                    });
                if intact {
                    manifest.chunks.insert(c, counts.clone());
                    for (name, e) in entries {
                        manifest.files.insert(name.clone(), e.clone());
                    }
                }
            }
        }
    } else if progress_path.exists() {
        return Err(Error::Invalid(format!(
            "{} exists: an interrupted run is there; add --resume to continue it, or use another directory",
            progress_path.display()
        )));
    }
    let checker = CollisionChecker::new(
        Gripper::franka(setup.scene.checker().gripper().opening()).expect("valid opening"),
    );
    let chunks = spec.trajectories.div_ceil(spec.chunk);
    let done_slots = |m: &Manifest| m.chunks.values().map(|c| c.slots).sum::<u64>();
    progress(done_slots(&manifest));
    let done = std::sync::atomic::AtomicU64::new(done_slots(&manifest));
    // Each chunk's files are written while the next chunk's slots run: the writing, one
    // task, takes one thread and the slots the rest (and all of them once it is done).
    // A chunk enters the progress file once its files are complete, as before.
    let write = |(c, slots): (u64, Vec<Slot>)| (c, write_chunk(dir, c, c * spec.chunk, &slots));
    let record = |manifest: &mut Manifest, written: Option<(u64, Result<_>)>| -> Result<()> {
        if let Some((c, w)) = written {
            let (entries, counts) = w?;
            manifest.files.extend(entries);
            manifest.chunks.insert(c, counts);
            write_json(&progress_path, manifest)?;
        }
        Ok(())
    };
    let mut pending: Option<(u64, Vec<Slot>)> = None;
    for c in (0..chunks).filter(|c| c % shard.count == shard.index) {
        if manifest.chunks.contains_key(&c) {
            continue;
        }
        let first = c * spec.chunk;
        let last = ((c + 1) * spec.chunk).min(spec.trajectories);
        let run = || -> Vec<Slot> {
            (first..last)
                .into_par_iter()
                .map(|k| {
                    let s = run_slot(k, setup, spec, &checker);
                    progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                    s
                })
                .collect()
        };
        let (slots, previous) = rayon::join(run, || pending.take().map(write));
        record(&mut manifest, previous)?;
        pending = Some((c, slots));
    }
    record(&mut manifest, pending.map(write))?;
    manifest.counts = Counts::default();
    for c in manifest.chunks.values() {
        manifest.counts.add(c);
    }
    // The roadmap joins all trajectories, so a shard leaves it to `merge`.
    if shard.count == 1 {
        relabel(dir, &mut manifest, &setup.scene)?;
    }
    write_json(&manifest_path, &manifest)?;
    let _ = std::fs::remove_file(&progress_path);
    Ok(manifest)
}

/// Reads a manifest (or progress) file.
pub fn read_manifest(path: &Path) -> Result<Manifest> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::File(format!("{}: {e}", path.display())))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| Error::File(format!("{}: not a dataset manifest: {e}", path.display())))?;
    if m.format != FORMAT {
        return Err(Error::File(format!(
            "{}: unknown format {:?} (expected {FORMAT})",
            path.display(),
            m.format
        )));
    }
    if let Some(s) = m.shard
        && s.index >= s.count
    {
        return Err(Error::File(format!(
            "{}: shard {} of {} (the index must be below the count)",
            path.display(),
            s.index,
            s.count
        )));
    }
    Ok(m)
}

/// The manifest of the complete dataset in `dir`, with every file it lists checked
/// ([`verify`]): what a reader of the dataset's files opens it with.
pub fn open(dir: &Path) -> Result<Manifest> {
    let m = read_manifest(&dir.join("manifest.json"))?;
    verify(dir, &m)?;
    Ok(m)
}

/// The files of `m` whose SHA-256 or row count does not match it, or that are gone.
fn corrupted_files(dir: &Path, m: &Manifest) -> Vec<String> {
    m.files
        .iter()
        .filter(|(name, e)| {
            let file = dir.join(name);
            !(files::sha256(&file).is_ok_and(|h| h == e.sha256)
                && files::row_count(&file).is_ok_and(|r| r == e.rows))
        })
        .map(|(name, _)| name.clone())
        .collect()
}

/// Checks every file `m` lists in `dir` against its SHA-256 and row count: every reader
/// that trains on, merges or relabels a dataset calls it, so none works on a corrupted
/// one.
pub fn verify(dir: &Path, m: &Manifest) -> Result<()> {
    let bad = corrupted_files(dir, m);
    if bad.is_empty() {
        return Ok(());
    }
    Err(Error::File(format!(
        "{}: {} of {} files do not match the manifest (checksum or row count): {}",
        dir.display(),
        bad.len(),
        m.files.len(),
        bad.join(", ")
    )))
}

/// Rewrites the trajectory files of a complete dataset with roadmap labels (see
/// [`RoadmapConfig`]; nothing to do when it is off), updating their checksums and
/// recording what it did in `manifest`. The labels are computed from the files'
/// `trajectory_length`, so running it again gives the same bytes. Only the columns the
/// roadmap needs are held while it runs; each file is read again, whole, to be rewritten.
fn relabel(dir: &Path, manifest: &mut Manifest, scene: &Scene) -> Result<()> {
    let config = &manifest.spec.roadmap;
    if config.neighbours == 0 {
        return Ok(());
    }
    let names: Vec<String> = manifest
        .files
        .keys()
        .filter(|n| n.starts_with("trajectories-"))
        .cloned()
        .collect();
    let total: u64 = names.iter().map(|n| manifest.files[n].rows).sum();
    if total >= u32::MAX as u64 {
        return Err(Error::Invalid(format!(
            "{}: {total} waypoints; roadmap labels join fewer than 2^32 (set [roadmap] neighbours = 0 or make a smaller dataset)",
            dir.display()
        )));
    }
    let total = total as usize;
    let mut poses = Vec::with_capacity(total);
    let (mut continues, mut own, mut goals) = (
        Vec::with_capacity(total),
        Vec::with_capacity(total),
        Vec::with_capacity(total),
    );
    /// What the roadmap reads of one file.
    struct Columns {
        poses: Vec<Pose>,
        trajectory: Vec<i64>,
        length: Vec<f32>,
        goal: Vec<i32>,
    }
    // Files are read and rewritten in parallel (each is decoded and encoded on its own);
    // an error is that of the first bad file in order, as when they went one by one.
    let read = |name: &String| -> Result<Columns> {
        let path = dir.join(name);
        let mut pose: [Vec<f32>; 9] = Default::default();
        for (c, column) in pose.iter_mut().zip(files::POSE_COLUMNS) {
            *c = files::read_f32_column(&path, column)?;
        }
        let trajectory = files::read_i64_column(&path, "trajectory")?;
        let length = files::read_f32_column(&path, "trajectory_length")?;
        let goal = files::read_i32_column(&path, "goal")?;
        let r = trajectory.len();
        if pose.iter().any(|c| c.len() != r) || length.len() != r || goal.len() != r {
            return Err(Error::File(format!(
                "{}: columns of different lengths",
                path.display()
            )));
        }
        let poses = (0..r)
            .map(|i| {
                let v: [f64; 9] = std::array::from_fn(|k| pose[k][i] as f64);
                nmf_core::se3::pose_from_vec9(&v)
                    .map_err(|e| Error::File(format!("{}: row {i}: {e}", path.display())))
            })
            .collect::<Result<Vec<Pose>>>()?;
        Ok(Columns {
            poses,
            trajectory,
            length,
            goal,
        })
    };
    let mut previous: Option<i64> = None;
    let mut rows = Vec::with_capacity(names.len());
    for columns in names.par_iter().map(read).collect::<Vec<_>>() {
        let Columns {
            poses: file_poses,
            trajectory,
            length,
            goal,
        } = columns?;
        for &t in &trajectory {
            if let Some(p) = previous {
                continues.push(p == t);
            }
            previous = Some(t);
        }
        // Each file's first row among all and its row count.
        rows.push((poses.len(), trajectory.len()));
        poses.extend(file_poses);
        own.extend_from_slice(&length);
        goals.extend_from_slice(&goal);
    }
    if previous.is_some() {
        continues.push(false);
    }
    let (labels, goals, stats) =
        roadmap::shortest_labels(&poses, &continues, &own, &goals, scene, config);
    drop((poses, continues, own));
    let rewrite = |(name, &(at, rows)): (&String, &(usize, usize))| -> Result<String> {
        let path = dir.join(name);
        let mut c = files::read_trajectories(&path)?;
        if c.trajectory.len() != rows {
            return Err(Error::File(format!(
                "{}: changed while its labels were computed",
                path.display()
            )));
        }
        c.path_length.copy_from_slice(&labels[at..at + rows]);
        c.goal.copy_from_slice(&goals[at..at + rows]);
        files::write_trajectories(&path, &c)?;
        files::sha256(&path)
    };
    let sums: Vec<Result<String>> = names.par_iter().zip(&rows).map(rewrite).collect();
    for (name, sum) in names.iter().zip(sums) {
        manifest.files.get_mut(name).expect("listed").sha256 = sum?;
    }
    manifest.roadmap = Some(stats);
    Ok(())
}

/// Joins the manifests of all shards of one run in `dir` into `manifest.json`, which
/// equals the manifest of the same run unsharded; `scene` gives the run's planning scene
/// (see [`place_scene`]) for the roadmap labels, which join the trajectories of all
/// shards.
pub fn merge(dir: &Path, scene: impl FnOnce(&DatasetSpec) -> Result<Scene>) -> Result<Manifest> {
    let _lock = nmf_core::io::lock_dir(dir)?;
    let mut shards: Vec<Manifest> = Vec::new();
    let entries =
        std::fs::read_dir(dir).map_err(|e| Error::File(format!("{}: {e}", dir.display())))?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("manifest.shard-"))
        })
        .collect();
    paths.sort();
    for p in &paths {
        shards.push(read_manifest(p)?);
    }
    let Some(first) = shards.first() else {
        return Err(Error::Invalid(format!(
            "{}: no shard manifests (manifest.shard-I-of-N.json) to merge",
            dir.display()
        )));
    };
    let n = first.shard.map_or(1, |s| s.count);
    let mut seen = vec![false; n as usize];
    let mut merged = Manifest {
        shard: None,
        counts: Counts::default(),
        chunks: BTreeMap::new(),
        files: BTreeMap::new(),
        ..first.clone()
    };
    for s in &shards {
        if s.fingerprint != first.fingerprint || s.shard.map(|x| x.count) != Some(n) {
            return Err(Error::Invalid(format!(
                "{}: shard manifests of different runs",
                dir.display()
            )));
        }
        verify(dir, s)?;
        seen[s.shard.expect("shard").index as usize] = true;
        merged.chunks.extend(s.chunks.clone());
        merged.files.extend(s.files.clone());
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(Error::Invalid(format!(
            "{}: shard {missing} of {n} is missing",
            dir.display()
        )));
    }
    for c in merged.chunks.values() {
        merged.counts.add(c);
    }
    if merged.spec.roadmap.neighbours > 0 {
        let scene = scene(&merged.spec)?;
        relabel(dir, &mut merged, &scene)?;
    }
    write_json(&dir.join("manifest.json"), &merged)?;
    Ok(merged)
}

/// What `nmf dataset info` reports.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetInfo {
    pub manifest: PathBuf,
    pub object: String,
    pub counts: Counts,
    pub files: usize,
    /// Files whose checksum or row count does not match the manifest (or that are gone).
    pub corrupted: Vec<String>,
    pub trajectory_rows: u64,
    pub collision_rows: u64,
    /// Histogram of the path-length labels: bin edges (m) and counts.
    pub histogram_edges: Vec<f64>,
    pub histogram: Vec<u64>,
}

/// Verifies the checksums of every file and histograms the path-length labels.
pub fn inspect(dir: &Path, bins: usize) -> Result<DatasetInfo> {
    check::count("bins", bins, 1, 1_000_000)?;
    let path = dir.join("manifest.json");
    if !path.exists() {
        return Err(Error::File(format!(
            "{}: no manifest.json (an unfinished run leaves progress*.json; sharded runs need `nmf dataset merge`)",
            dir.display()
        )));
    }
    let m = read_manifest(&path)?;
    let phi = m.spec.densify.phi;
    let edges: Vec<f64> = (0..=bins).map(|i| phi * i as f64 / bins as f64).collect();
    let mut histogram = vec![0u64; bins];
    let corrupted = corrupted_files(dir, &m);
    let (mut trajectory_rows, mut collision_rows) = (0, 0);
    for (name, e) in &m.files {
        if corrupted.contains(name) {
            continue;
        }
        let file = dir.join(name);
        if name.starts_with("trajectories-") {
            trajectory_rows += e.rows;
            for v in files::read_f32_column(&file, "path_length")? {
                let b = ((v as f64 / phi * bins as f64) as usize).min(bins - 1);
                histogram[b] += 1;
            }
        } else {
            collision_rows += e.rows;
        }
    }
    Ok(DatasetInfo {
        manifest: path,
        object: m.spec.object.clone(),
        counts: m.counts.clone(),
        files: m.files.len(),
        corrupted,
        trajectory_rows,
        collision_rows,
        histogram_edges: edges,
        histogram,
    })
}

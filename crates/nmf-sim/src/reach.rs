//! Reaching episodes (the paper's ablation setting): the object placed at a random pose
//! on the table, static or moving with a constant velocity; the arm, started near it,
//! driven by MPPI on the learned grasp cost (or, for the oracle, by pose reaching to the
//! closest ground-truth grasp), one control step per simulation step.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use nmf_core::se3::{random_rotation, rotation_angle};
use nmf_core::{CollisionChecker, Gripper, Object, Pose, SdfGrid, TABLE_HEIGHT};
use nmf_model::Embedded;
use nmf_mpc::{GraspCost, Mppi, PoseReaching, State, TaskCost, World};
use nmf_robot::{IkOptions, Robot, WorldSpheres};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// How episodes are drawn and judged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ReachConfig {
    /// Simulation (= control) steps per episode of `nmf eval reach` (paper: 1,000).
    pub steps: usize,
    /// World x range (m) of the object's place; its yaw is uniform.
    pub place_x: [f64; 2],
    /// World y range (m) of the object's place. A moving object stays in this area.
    pub place_y: [f64; 2],
    /// Speed range (m/s) of a moving object, in a random direction in the table plane.
    pub speed: [f64; 2],
    /// Distance range (m) of the start TCP from a random grasp's TCP.
    pub start_translation: [f64; 2],
    /// Largest rotation (rad) of the start away from that grasp's orientation.
    pub start_rotation: f64,
    /// A grasp is reached when the last step is within this TCP distance (m) ...
    pub reach_translation: f64,
    /// ... and this rotation (degrees) of the closest grasp, with no collision.
    pub reach_rotation_deg: f64,
    /// Which grasp is the closest one the errors are measured to: "path_length" (the
    /// paper's: the least path length of the free open gripper, straight where that is
    /// clear, else planned around the object) or "keypoints" (the least mean keypoint
    /// distance).
    pub closest: ClosestGrasp,
    /// With `closest = "path_length"`: at most this many grasps a step are planned to
    /// (nearest by keypoint distance first) when the straight motion to them is blocked.
    pub closest_plans: usize,
}

/// Which grasp the reach metrics measure the hand against.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ClosestGrasp {
    /// The paper's: the grasp the free open gripper has the shortest path to (mean
    /// keypoint metric, as the labels count it) — straight where that motion is clear of
    /// object and table, else around them by RRT-Connect with shortcutting. The keypoint
    /// distance bounds every path from below, so grasps are tried nearest first and the
    /// search stops once none can be shorter.
    #[default]
    PathLength,
    /// The grasp of least mean keypoint distance: the straight-line bound, blind to the
    /// object between.
    Keypoints,
}

impl Default for ReachConfig {
    fn default() -> Self {
        ReachConfig {
            steps: 1000,
            place_x: [0.4, 0.6],
            place_y: [-0.2, 0.2],
            speed: [0.005, 0.015],
            start_translation: [0.15, 0.3],
            start_rotation: std::f64::consts::FRAC_PI_4,
            reach_translation: 0.02,
            reach_rotation_deg: 15.0,
            closest: ClosestGrasp::PathLength,
            closest_plans: 8,
        }
    }
}

impl ReachConfig {
    pub fn validate(&self) -> Result<()> {
        let range = |name: &str, r: [f64; 2], lo: f64, hi: f64| {
            if r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi {
                Ok(())
            } else {
                Err(Error::Config(format!(
                    "reach.{name} = {r:?} must be [min, max] with {lo} <= min <= max <= {hi}"
                )))
            }
        };
        if self.steps == 0 || self.steps > 1_000_000 {
            return Err(Error::Config(format!(
                "reach.steps = {} is out of range 1 ..= 1000000",
                self.steps
            )));
        }
        range("place_x", self.place_x, -2.0, 2.0)?;
        range("place_y", self.place_y, -2.0, 2.0)?;
        range("speed", self.speed, 0.0, 1.0)?;
        range("start_translation", self.start_translation, 0.0, 1.0)?;
        let positive = |name: &str, v: f64, hi: f64| {
            if v.is_finite() && v >= 0.0 && v <= hi {
                Ok(())
            } else {
                Err(Error::Config(format!(
                    "reach.{name} = {v} must be in [0, {hi}]"
                )))
            }
        };
        positive("start_rotation", self.start_rotation, std::f64::consts::PI)?;
        positive("reach_translation", self.reach_translation, 1.0)?;
        positive("reach_rotation_deg", self.reach_rotation_deg, 180.0)?;
        if self.closest_plans > 1000 {
            return Err(Error::Config(format!(
                "reach.closest_plans = {} is out of range 0 ..= 1000",
                self.closest_plans
            )));
        }
        Ok(())
    }

    /// A moving object's velocity: a speed in `speed`, in a random direction in the table
    /// plane.
    pub(crate) fn draw_velocity(&self, rng: &mut ChaCha8Rng) -> Vector3<f64> {
        let speed = uniform(rng, self.speed);
        let a = rng.random_range(0.0..std::f64::consts::TAU);
        Vector3::new(speed * a.cos(), speed * a.sin(), 0.0)
    }

    /// Whether an object placed at `start` (world; its x and y in the placement area)
    /// and moving at `velocity` is still in the area after `seconds`.
    pub(crate) fn keeps_inside(
        &self,
        start: &Vector3<f64>,
        velocity: &Vector3<f64>,
        seconds: f64,
    ) -> bool {
        let end = start + velocity * seconds;
        let inside = |v: f64, r: [f64; 2]| v >= r[0] - 1e-9 && v <= r[1] + 1e-9;
        inside(end.x, self.place_x) && inside(end.y, self.place_y)
    }
}

/// Static or moving object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Static,
    Dynamic,
}

/// A uniform draw from the range `[min, max]` (`min` when the range is a point).
pub(crate) fn uniform(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    if r[1] > r[0] {
        rng.random_range(r[0]..=r[1])
    } else {
        r[0]
    }
}

impl Mode {
    /// "static" or "moving", for people.
    pub fn describe(self) -> &'static str {
        match self {
            Mode::Static => "static",
            Mode::Dynamic => "moving",
        }
    }
}

/// What drives the arm.
pub enum Controller<'a> {
    /// MPPI on the learned grasp cost of this embedded object.
    Learned(&'a Embedded),
    /// MPPI on pose reaching to the closest ground-truth grasp, recomputed each step.
    Oracle,
}

/// The object, the robot and the grasp set an evaluation runs on.
pub struct Bench {
    pub robot: Robot,
    pub acceleration_limits: Vec<f64>,
    pub object: Object,
    pub grid: SdfGrid,
    pub checker: CollisionChecker,
    /// The object resting on the table at the world origin (a stable pose).
    pub rest: Pose,
    /// Ground-truth grasps, gripper frame in the object frame, and their antipodal
    /// scores.
    pub grasps: Vec<Pose>,
    pub grasp_scores: Vec<f64>,
    /// The sampler the grasps were drawn with; its tests say whether another pose is a
    /// grasp ([`nmf_grasp::GraspConfig::grasp_through`]).
    pub grasp_config: nmf_grasp::GraspConfig,
    /// The link carrying the gripper's spheres.
    pub gripper_link: Option<usize>,
    pub ik: IkOptions,
    /// Each grasp's physics verdict with the object at `rest` and the hand straight in
    /// from the pre-grasp, found when the oracle first asks (a placement on the table does
    /// not change it), and the pre-grasp distance and physics they were found with.
    pub(crate) holds: std::sync::Mutex<HoldCache>,
    /// The free open gripper around the object at `rest`, for the path lengths of
    /// [`ClosestGrasp::PathLength`]: an object moved on the table (shifted, turned about
    /// the vertical) stands to the table as at rest, so its frame maps onto this scene's.
    pub(crate) path_scene: nmf_plan::Scene,
}

/// TCP bounds of the path-length scene around the object at rest (the dataset's default
/// bounds about its place), and the spacing (m) of the checks along a straight motion.
pub(crate) const PATH_BOUNDS: [[f64; 3]; 2] = [[-0.3, -0.35, 0.0], [0.3, 0.35, 0.6]];
const STRAIGHT_SPACING: f64 = 0.01;

/// Physics verdicts of a bench's grasps (see [`Bench::holds`]'s field).
#[derive(Default)]
pub(crate) struct HoldCache {
    pub key: Option<(f64, crate::PhysicsConfig)>,
    pub verdicts: Vec<Option<bool>>,
}

/// One episode's draw.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeSpec {
    pub index: usize,
    /// The object's world pose at step 0 and its velocity (m/s, world).
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub object_pose: Pose,
    pub velocity: [f64; 3],
    pub start: Vec<f64>,
}

/// The state of one simulation step (after the step's motion).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepRecord {
    pub episode: usize,
    pub step: usize,
    pub time: f64,
    /// The arm's joint positions after the step.
    pub q: Vec<f64>,
    /// Errors to the closest grasp (see [`ClosestGrasp`]): between TCP positions (m),
    /// and between orientations (degrees); that grasp's index and the path length to it
    /// (m).
    pub translation_error: f64,
    pub rotation_error_deg: f64,
    pub grasp: usize,
    pub path_length: f64,
    /// The open gripper intersects the object (exact check) or the table.
    pub gripper_collision: bool,
    /// An arm sphere (the gripper's left out) touches the table or the object.
    pub arm_collision: bool,
    /// The commanded motion would have left the joint position or velocity limits (the
    /// simulation holds the arm at them).
    pub limit_violation: bool,
    /// What the learned fields say at the gripper pose after the step (path length, m;
    /// collision probability); none for the oracle.
    pub predicted: Option<nmf_model::Prediction>,
    /// MPPI samples discarded for a NaN or infinite cost.
    pub discarded: usize,
    /// Wall time of the control step and its task-cost (model) part, seconds.
    pub control_seconds: f64,
    pub task_seconds: f64,
}

/// One episode's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeResult {
    pub spec: EpisodeSpec,
    pub steps: Vec<StepRecord>,
    /// Within the thresholds at the last step, with no collision there.
    pub reached: bool,
    pub within_thresholds: bool,
    pub collision_at_end: bool,
}

/// The hand's errors to the closest grasp: between the TCPs (m) and between their
/// orientations (degrees), and that grasp's index.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GraspError {
    pub grasp: usize,
    pub translation: f64,
    pub rotation_deg: f64,
    /// The path length to it (m): see [`ClosestGrasp`].
    pub path_length: f64,
}

/// What one control step commands ([`Bench::control`]), and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Command {
    /// The joint positions and velocities to be at after one control period, and the
    /// acceleration (within its limits) that gets there from the measured state.
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
    /// A position or velocity limit had to be enforced.
    pub limited: bool,
    /// Lowest and weighted mean cost of the step's samples.
    pub best_cost: f64,
    pub mean_cost: f64,
    /// The learned fields at the measured state's gripper pose; none for the oracle.
    pub predicted: Option<nmf_model::Prediction>,
    /// MPPI samples discarded for a NaN or infinite cost.
    pub discarded: usize,
    /// Wall time of the step (the descent guide's included) and the time spent in the
    /// task cost (the model), the guide's descent of the field counted in it though it
    /// runs beside the rollouts, seconds.
    pub seconds: f64,
    pub task_seconds: f64,
}

impl Bench {
    /// The learned grasp cost of the object at `object_pose` moving at `velocity`, with
    /// the cost terms of `costs` (the bench knows the object's mesh: see
    /// [`nmf_mpc::CostConfig::grasp_geometry`]).
    pub fn grasp_cost<'a>(
        &'a self,
        field: &'a Embedded,
        object_pose: Pose,
        velocity: Vector3<f64>,
        costs: &nmf_mpc::CostConfig,
    ) -> GraspCost<'a> {
        GraspCost {
            field,
            object_pose,
            velocity,
            collision_weight: costs.grasp_collision,
            threshold: costs.grasp_threshold,
            precision: costs.precision,
            geometry: costs.grasp_geometry.then_some(nmf_mpc::ObjectGeometry {
                object: &self.object,
                grid: &self.grid,
                checker: &self.checker,
            }),
        }
    }

    /// The object's world pose at time `t` of an episode.
    fn object_at(&self, spec: &EpisodeSpec, t: f64) -> Pose {
        let v = Vector3::from(spec.velocity) * t;
        Translation3::from(v) * spec.object_pose
    }

    /// Draws episode `index` (its own seeded stream): the object's pose and velocity
    /// (the object stays in the area for `config.steps` steps of `dt` seconds), then a
    /// start configuration near a random grasp that is collision-free and within the
    /// limits.
    pub fn draw_episode(
        &self,
        config: &ReachConfig,
        mode: Mode,
        dt: f64,
        seed: u64,
        index: usize,
    ) -> Result<EpisodeSpec> {
        let mut rng = ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(
            seed ^ nmf_core::seed::mix(index as u64 + 1),
        ));
        let duration = config.steps as f64 * dt;
        self.check_reach(config, config.start_translation[1])?;
        for _ in 0..1000 {
            let x = uniform(&mut rng, config.place_x);
            let y = uniform(&mut rng, config.place_y);
            let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let velocity = match mode {
                Mode::Static => Vector3::zeros(),
                Mode::Dynamic => config.draw_velocity(&mut rng),
            };
            if !config.keeps_inside(&Vector3::new(x, y, 0.0), &velocity, duration) {
                continue;
            }
            let velocity = velocity.into();
            let object_pose = Translation3::new(x, y, 0.0)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
                * self.rest;
            let mut spec = EpisodeSpec {
                index,
                object_pose,
                velocity,
                start: Vec::new(),
            };
            if let Some(q) = self.draw_start(config, &spec, &mut rng) {
                spec.start = q;
                return Ok(spec);
            }
        }
        Err(Error::Episode(format!(
            "episode {index}: no collision-free start the arm reaches near the object in 1000 draws"
        )))
    }

    /// An error at once, instead of a thousand draws, when no grasp of the object
    /// anywhere in the placement area is within the arm's reach (a base far from the
    /// table, a placement area beyond the arm); `slack` (m) is how far from a grasp the
    /// TCP may start.
    pub(crate) fn check_reach(&self, config: &ReachConfig, slack: f64) -> Result<()> {
        let base = self.robot.base().translation.vector;
        let nearest = Vector3::new(
            base.x.clamp(config.place_x[0], config.place_x[1]),
            base.y.clamp(config.place_y[0], config.place_y[1]),
            0.0,
        );
        let grasp = self
            .grasps
            .iter()
            .map(|g| (self.rest * g * Gripper::tcp()).translation.vector.norm())
            .fold(0.0, f64::max);
        let gap = (nearest - base).norm() - grasp - slack;
        let reach = self.robot.reach();
        if gap > reach {
            return Err(Error::Episode(format!(
                "no grasp can be reached: the placement area (reach.place_x {:?}, reach.place_y {:?}) is {:.2} m from the robot's base at {:?}, and its TCP reaches at most {reach:.2} m (check robot.base)",
                config.place_x,
                config.place_y,
                (nearest - base).norm(),
                [base.x, base.y, base.z],
            )));
        }
        Ok(())
    }

    fn draw_start(
        &self,
        config: &ReachConfig,
        spec: &EpisodeSpec,
        rng: &mut ChaCha8Rng,
    ) -> Option<Vec<f64>> {
        if self.grasps.is_empty() {
            return None;
        }
        let mut spheres = WorldSpheres::default();
        for _ in 0..20 {
            let g = spec.object_pose * self.grasps[rng.random_range(0..self.grasps.len())];
            let tcp = g * Gripper::tcp();
            let dir = random_rotation(rng) * Vector3::x();
            let dist = rng.random_range(config.start_translation[0]..=config.start_translation[1]);
            let axis = nalgebra::Unit::new_normalize(random_rotation(rng) * Vector3::z());
            let angle = rng.random_range(0.0..=config.start_rotation);
            let target = Translation3::from(dir * dist)
                * tcp
                * UnitQuaternion::from_axis_angle(&axis, angle);
            let r = self.robot.ik(&target, self.robot.home(), &self.ik);
            if !r.success || !self.robot.within_limits(&r.q) {
                continue;
            }
            let (gripper, arm) = self.collisions(&r.q, &spec.object_pose, &mut spheres);
            if !gripper && !arm && !self.robot.self_collides(&mut spheres) {
                return Some(r.q);
            }
        }
        None
    }

    /// (gripper collides with object or table, arm collides with table or object) at `q`;
    /// leaves the world frames of `q` in `spheres` ([`nmf_robot::Robot::world_frames`]).
    fn collisions(
        &self,
        q: &[f64],
        object_pose: &Pose,
        spheres: &mut WorldSpheres,
    ) -> (bool, bool) {
        self.robot.world_frames(q, spheres);
        let gripper = self.robot.tcp_of(spheres) * Gripper::tcp().inverse();
        let in_object = object_pose.inverse() * gripper;
        let g = self.checker.collides_exact(&self.object, &in_object)
            || self.checker.hits_table_exact(&gripper);
        let arm = self
            .robot
            .hits_table(spheres, TABLE_HEIGHT, self.gripper_link)
            || self
                .robot
                .hits_object(spheres, object_pose, &self.grid, self.gripper_link);
        (g, arm)
    }

    /// The closest grasp (world frame) to a gripper pose, by mean keypoint distance.
    fn closest_grasp(&self, gripper: &Pose, object_pose: &Pose) -> (usize, Pose) {
        let mut best = (usize::MAX, f64::INFINITY, Pose::identity());
        for (i, g) in self.grasps.iter().enumerate() {
            let w = object_pose * g;
            let d = nmf_core::step_length(gripper, &w);
            if d < best.1 {
                best = (i, d, w);
            }
        }
        (best.0, best.2)
    }

    /// The reach errors of the hand at `q` to the closest grasp of the object at
    /// `object_pose`, as `config.closest` measures it.
    pub fn grasp_error(&self, q: &[f64], object_pose: &Pose, config: &ReachConfig) -> GraspError {
        self.grasp_error_at(
            &(self.robot.tcp(q) * Gripper::tcp().inverse()),
            object_pose,
            config,
        )
    }

    /// [`Bench::grasp_error`] of the open gripper at `gripper` (world frame).
    pub fn grasp_error_at(
        &self,
        gripper: &Pose,
        object_pose: &Pose,
        config: &ReachConfig,
    ) -> GraspError {
        let (grasp, path_length) = match config.closest {
            ClosestGrasp::Keypoints => {
                let (i, goal) = self.closest_grasp(gripper, object_pose);
                (i, nmf_core::step_length(gripper, &goal))
            }
            ClosestGrasp::PathLength => {
                self.closest_by_path(&(object_pose.inverse() * gripper), config.closest_plans)
            }
        };
        let goal = object_pose * self.grasps[grasp];
        let (a, b) = (gripper * Gripper::tcp(), goal * Gripper::tcp());
        GraspError {
            grasp,
            translation: (a.translation.vector - b.translation.vector).norm(),
            rotation_deg: rotation_angle(&a.rotation, &b.rotation).to_degrees(),
            path_length,
        }
    }

    /// The grasp the open gripper at `hand` (object frame) has the shortest path to, and
    /// that length (see [`ClosestGrasp::PathLength`]); at most `plans` plans. From a pose
    /// in collision or out of the bounds, or when no path is found, the keypoint-nearest
    /// grasp and its distance.
    fn closest_by_path(&self, hand: &Pose, plans: usize) -> (usize, f64) {
        let distances: Vec<f64> = self
            .grasps
            .iter()
            .map(|g| nmf_core::step_length(hand, g))
            .collect();
        let (nearest, distance) = distances
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .expect("a bench has grasps");
        let scene = &self.path_scene;
        let clear = |g: &Pose| scene.straight_is_clear(hand, g, STRAIGHT_SPACING);
        // Most steps end here: the straight motion to the nearest grasp is clear, and no
        // path to another grasp can be shorter than its distance.
        if !scene.is_valid(&(scene.object_pose() * hand)) || clear(&self.grasps[nearest]) {
            return (nearest, distance);
        }
        let mut order: Vec<(f64, usize)> = distances.into_iter().zip(0..).collect();
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let at = |p: &Pose| scene.object_pose() * p;
        // One fixed seed: the same pose gives the same answer.
        let mut rng = ChaCha8Rng::seed_from_u64(0x7061_7468);
        let planner = nmf_plan::PlannerConfig::default();
        let (mut best, mut planned): (Option<(usize, f64)>, usize) = (None, 0);
        for &(distance, i) in &order {
            if best.is_some_and(|(_, b)| distance >= b) {
                break;
            }
            let g = &self.grasps[i];
            // The nearest is blocked (above); a later grasp reached straight has the
            // keypoint distance, as a roadmap edge counts it, and no grasp after it is
            // nearer.
            if i != nearest && clear(g) {
                best = Some((i, distance));
                break;
            }
            if planned == plans {
                break;
            }
            planned += 1;
            if let Ok(path) = nmf_plan::plan(&at(hand), &at(g), scene, &planner, &mut rng) {
                let length = nmf_core::path_length(&path.poses);
                if best.is_none_or(|(_, b)| length < b) {
                    best = Some((i, length));
                }
            }
        }
        best.unwrap_or((nearest, distance))
    }

    /// The controller's guide ([`Mppi::set_guide`], `[cost] guide_speed`): a plan that
    /// descends the learned path length from `state` over the horizon — the gripper frame
    /// along −∇V̂ (object frame, rotation weighed by [`crate::grasp::ROTATION_LEVER`]) at
    /// min(guide_speed, C / guide_time_constant), C = V̂ + w_c·[p̂ ≥ τ] the grasp cost
    /// there, carried with the object at `velocity` (its pose now `object_pose`, world),
    /// the joints accelerating within their limits towards the damped least-squares joint
    /// velocity of that twist (in 0.1 s).
    pub(crate) fn descent_guide(
        &self,
        field: &Embedded,
        mpc: &Mppi,
        state: &State,
        object_pose: &Pose,
        velocity: &Vector3<f64>,
    ) -> Vec<f64> {
        const DAMPING: f64 = 1e-4;
        const ACCELERATE: f64 = 0.1;
        let costs = mpc.costs();
        let (speed, time_constant) = (costs.guide_speed, costs.guide_time_constant);
        let collision = (costs.grasp_collision, costs.grasp_threshold);
        let dof = self.robot.dof();
        let dts = mpc.config().step_lengths();
        let (mut q, mut qd) = (state.q.clone(), state.qd.clone());
        let mut guide = Vec::with_capacity(dts.len() * dof);
        let mut elapsed = 0.0;
        for dt in dts {
            let (tcp, jac) = self.robot.tcp_and_jacobian(&q);
            let g = tcp * Gripper::tcp().inverse();
            let object = Translation3::from(velocity * elapsed) * object_pose;
            let (c, grad) = crate::grasp::learned_cost(field, &(object.inverse() * g), collision);
            // Slower as the grasp cost falls (and never up the slope where a linear V̂
            // dips below zero).
            let v = if c.is_finite() {
                (c / time_constant).clamp(0.0, speed)
            } else {
                0.0
            };
            let (origin, omega) = match crate::grasp::descent(&grad) {
                Some((down, turn, norm)) => (
                    down * (v / norm),
                    turn * (v / norm / crate::grasp::ROTATION_LEVER),
                ),
                None => (Vector3::zeros(), Vector3::zeros()),
            };
            let r = object.rotation;
            let omega = r * omega;
            let lever = tcp.translation.vector - g.translation.vector;
            let linear = r * origin + velocity + omega.cross(&lever);
            let twist =
                nalgebra::Vector6::new(linear.x, linear.y, linear.z, omega.x, omega.y, omega.z);
            let jjt = &jac * jac.transpose() + nalgebra::Matrix6::identity() * DAMPING;
            let want = jjt
                .cholesky()
                .map(|ch| jac.transpose() * ch.solve(&twist))
                .unwrap_or_else(|| nalgebra::DVector::zeros(dof));
            for j in 0..dof {
                let limit = self.acceleration_limits[j];
                let a = ((want[j] - qd[j]) / ACCELERATE.max(dt)).clamp(-limit, limit);
                guide.push(a);
                qd[j] += a * dt;
                q[j] += qd[j] * dt;
            }
            elapsed += dt;
        }
        guide
    }

    /// One control step, as a robot loop calls it: from the measured joint state and the
    /// object's observed pose and velocity (world), the command for the next control
    /// period — MPPI on the learned grasp cost, or the oracle's pose reaching to the
    /// grasp closest to the hand now — integrated within the robot's limits.
    pub fn control(
        &self,
        mpc: &mut Mppi,
        controller: &Controller,
        state: &State,
        object_pose: &Pose,
        velocity: &Vector3<f64>,
    ) -> Command {
        let world = World {
            robot: &self.robot,
            object: Some((&self.grid, *object_pose)),
            gripper_link: self.gripper_link,
        };
        let gripper = self.robot.tcp(&state.q) * Gripper::tcp().inverse();
        let mut guide_seconds = 0.0;
        let (report, predicted) = match controller {
            Controller::Learned(field) => {
                let task = self.grasp_cost(field, *object_pose, *velocity, mpc.costs());
                let predicted = field
                    .query(&[nmf_model::infer::pose9(&(object_pose.inverse() * gripper))])
                    .first()
                    .copied();
                let report = if mpc.costs().guide_speed > 0.0 {
                    let plan = |mpc: &Mppi| {
                        let started = std::time::Instant::now();
                        let guide = self.descent_guide(field, mpc, state, object_pose, velocity);
                        guide_seconds = started.elapsed().as_secs_f64();
                        guide
                    };
                    let report = mpc.step_guided(&world, &task as &dyn TaskCost, state, plan);
                    // Finite and of the horizon's length by construction; were it not,
                    // the step sampled the noise alone.
                    if !report.guided {
                        log::warn!("the descent guide was not a valid acceleration sequence");
                    }
                    report
                } else {
                    mpc.step(&world, &task as &dyn TaskCost, state)
                };
                (report, predicted)
            }
            Controller::Oracle => {
                let (_, goal) = self.closest_grasp(&gripper, object_pose);
                let task = PoseReaching {
                    goals: vec![goal],
                    velocity: *velocity,
                    rotation_weight: mpc.costs().reach_rotation,
                };
                (mpc.step(&world, &task as &dyn TaskCost, state), None)
            }
        };
        let mut next = state.clone();
        let qdd = self.limit_acceleration(&report.action);
        let limited = self.integrate(&mut next, &qdd, mpc.config().dt);
        Command {
            q: next.q,
            qd: next.qd,
            qdd,
            limited,
            best_cost: report.best_cost,
            mean_cost: report.mean_cost,
            predicted,
            discarded: report.discarded,
            seconds: report.seconds,
            task_seconds: report.task_seconds + guide_seconds,
        }
    }

    /// Runs one episode; `on_step` sees every step's record as it is made (progress).
    pub fn run_episode(
        &self,
        config: &ReachConfig,
        mpc: &mut Mppi,
        controller: &Controller,
        spec: &EpisodeSpec,
        on_step: &mut dyn FnMut(&StepRecord),
    ) -> EpisodeResult {
        let dt = mpc.config().dt;
        mpc.reset();
        let mut state = State {
            q: spec.start.clone(),
            qd: vec![0.0; self.robot.dof()],
        };
        let mut spheres = WorldSpheres::default();
        let mut steps = Vec::with_capacity(config.steps);
        let mut observed: Option<Pose> = None;
        for step in 0..config.steps {
            let t = step as f64 * dt;
            // The object's pose as observed now, and its velocity since the last look.
            let object_pose = self.object_at(spec, t);
            let velocity = match observed {
                Some(before) if mpc.costs().predict_motion => {
                    (object_pose.translation.vector - before.translation.vector) / dt
                }
                _ => Vector3::zeros(),
            };
            observed = Some(object_pose);
            let command = self.control(mpc, controller, &state, &object_pose, &velocity);
            state.q.clone_from(&command.q);
            state.qd.clone_from(&command.qd);
            let t1 = t + dt;
            let object_next = self.object_at(spec, t1);
            let gripper = self.robot.tcp(&state.q) * Gripper::tcp().inverse();
            let error = self.grasp_error_at(&gripper, &object_next, config);
            let (gc, ac) = self.collisions(&state.q, &object_next, &mut spheres);
            let predicted = match controller {
                Controller::Learned(field) => field
                    .query(&[nmf_model::infer::pose9(&(object_next.inverse() * gripper))])
                    .first()
                    .copied(),
                Controller::Oracle => None,
            };
            steps.push(StepRecord {
                episode: spec.index,
                step,
                time: t1,
                q: state.q.clone(),
                translation_error: error.translation,
                rotation_error_deg: error.rotation_deg,
                grasp: error.grasp,
                path_length: error.path_length,
                gripper_collision: gc,
                arm_collision: ac,
                limit_violation: command.limited,
                predicted,
                discarded: command.discarded,
                control_seconds: command.seconds,
                task_seconds: command.task_seconds,
            });
            on_step(steps.last().expect("just pushed"));
        }
        let last = steps.last().expect("at least one step");
        let within = last.translation_error <= config.reach_translation
            && last.rotation_error_deg <= config.reach_rotation_deg;
        let collision_at_end = last.gripper_collision || last.arm_collision;
        EpisodeResult {
            spec: spec.clone(),
            reached: within && !collision_at_end,
            within_thresholds: within,
            collision_at_end,
            steps,
        }
    }

    /// `action` within the acceleration limits.
    pub(crate) fn limit_acceleration(&self, action: &[f64]) -> Vec<f64> {
        action
            .iter()
            .zip(&self.acceleration_limits)
            .map(|(a, l)| a.clamp(-l, *l))
            .collect()
    }

    /// The arm follows the commanded accelerations within its limits (semi-implicit
    /// Euler); returns whether a position or velocity limit had to be enforced.
    pub(crate) fn integrate(&self, state: &mut State, action: &[f64], dt: f64) -> bool {
        let mut violated = false;
        for (j, joint) in self.robot.joints().iter().enumerate() {
            let a = action[j].clamp(-self.acceleration_limits[j], self.acceleration_limits[j]);
            let mut v = state.qd[j] + a * dt;
            if v.abs() > joint.velocity {
                violated = true;
                v = v.clamp(-joint.velocity, joint.velocity);
            }
            let mut q = state.q[j] + v * dt;
            if q < joint.lower || q > joint.upper {
                violated = true;
                q = q.clamp(joint.lower, joint.upper);
                v = 0.0;
            }
            state.q[j] = q;
            state.qd[j] = v;
        }
        violated
    }
}

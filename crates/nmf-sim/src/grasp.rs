//! Grasp trials (the paper's grasp-success table): the object at a random place and yaw
//! on the table; a grasp pose from the learned cost (sampling-based optimisation over
//! SE(3)) or, for the oracle, the best ground-truth grasp; pose-reaching MPC from the
//! robot's home through a pre-grasp to it; then the physics trial at the pose the arm
//! actually reached.

use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use nmf_core::se3::{random_rotation, rotation_angle};
use nmf_core::{Gripper, Pose};
use nmf_model::Embedded;
use nmf_model::metrics::quantile;
use nmf_mpc::{GraspCost, Mppi, PoseReaching, State, TaskCost, World};
use nmf_robot::WorldSpheres;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::physics::{Approach, ArmSphere, Outcome, PhysicsConfig, PhysicsObject, TrialResult};
use crate::reach::{Mode, uniform};
use crate::{Bench, Error, Result};

/// How grasp trials choose, reach and test a grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GraspTrialConfig {
    /// `nmf eval grasp`: the learned grasp pose by cross-entropy search over SE(3) on the
    /// grasp cost: poses per iteration, ...
    pub samples: usize,
    /// ... iterations, ...
    pub iterations: usize,
    /// ... and the elite count each next distribution is fitted to.
    pub elites: usize,
    /// The first iteration draws TCP positions within this distance (m) of the object's
    /// centre, orientations uniformly. (The object's place is drawn from [reach].)
    pub search_radius: f64,
    /// The arm reaches a pre-grasp this far (m) back along the approach first, then the grasp.
    pub pregrasp: f64,
    /// The MPC's noise variance ((rad/s^2)^2) from the pre-grasp on, in place of
    /// mpc.covariance: the broad noise that crosses the workspace fast jitters the hand on
    /// the last centimetres, where a finger that strays knocks the object.
    pub approach_covariance: f64,
    /// Simulated time (s) the pose-reaching MPC gets to bring the hand from home to the grasp.
    pub reach_seconds: f64,
    /// The hand is there when its TCP is within this distance (m) ...
    pub settle_translation: f64,
    /// ... and rotation (degrees) of the grasp; the physics trial closes the fingers there.
    pub settle_rotation_deg: f64,
    /// Robustness: the physics trial also runs this many times with the whole reach moved
    /// rigidly, so the grasp pose shifts by ...
    pub perturbations: usize,
    /// ... this distance (m, a random direction) ...
    pub perturb_translation: f64,
    /// ... and turns this much (degrees, a random axis through the TCP); trials.json says how
    /// many of them hold.
    pub perturb_rotation_deg: f64,
    /// The search's result is then refined by gradient descent on the learned path length
    /// (steps that would raise the cost, the collision term included, are not taken): at
    /// most this many steps ...
    pub refine_steps: usize,
    /// ... the first this long (m of hand motion; longer after a step that helps, halved
    /// after one that does not). 0 steps: the search's result as it is.
    pub refine_step: f64,
    /// `nmf eval grasp --mode dynamic`: the object rides a conveyor belt (at a speed in
    /// reach.speed, in a direction that keeps it in the placement area this long); the arm
    /// gets this many seconds before the fingers close regardless ...
    pub moving_seconds: f64,
    /// ... and closes them once the cost of the hand's pose (the learned V̂ + w_c·[p̂ ≥ τ];
    /// the oracle: the mean keypoint distance to its grasp; both a path length, m) is at most
    /// this ...
    pub close_cost: f64,
    /// ... and the TCP moves at most this fast (m/s) relative to the object.
    pub close_speed: f64,
    /// In both kinds of trial the fingers close only once the hand has stopped closing
    /// in: its cost (moving: the close rule's; at rest: the keypoint distance to the
    /// grasp, m) fell less than `close_fall` (m) over the last this many seconds (0: no
    /// wait). A hand still descending the field closes at the floor of its basin, not
    /// where it first crosses `close_cost`, and a reach closes where the arm settles, not
    /// where it first comes within the settle tolerance; a hand that lags a moving grasp
    /// by a steady margin closes once it stops gaining.
    pub close_window: f64,
    /// ... (see `close_window`).
    pub close_fall: f64,
}

impl Default for GraspTrialConfig {
    fn default() -> Self {
        GraspTrialConfig {
            samples: 500,
            iterations: 8,
            elites: 25,
            search_radius: 0.2,
            pregrasp: 0.08,
            approach_covariance: 0.0025,
            reach_seconds: 30.0,
            settle_translation: 0.003,
            settle_rotation_deg: 3.0,
            perturbations: 6,
            perturb_translation: 0.003,
            perturb_rotation_deg: 3.0,
            refine_steps: 100,
            refine_step: 0.002,
            moving_seconds: 20.0,
            close_cost: 0.005,
            close_speed: 0.01,
            close_window: 0.5,
            close_fall: 0.0005,
        }
    }
}

impl GraspTrialConfig {
    /// `perturbations` directions of the robustness test, drawn with `seed`: a translation
    /// of `perturb_translation` (TCP frame) and an axis to turn `perturb_rotation_deg` about.
    pub fn perturbation_directions(&self, seed: u64) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..self.perturbations)
            .map(|_| {
                (
                    random_rotation(&mut rng) * Vector3::x() * self.perturb_translation,
                    random_rotation(&mut rng) * Vector3::x(),
                )
            })
            .collect()
    }

    /// One perturbation as a motion of the gripper frame (a gripper pose `g` perturbed is
    /// `g · this`): its TCP moved by `translation` (TCP frame) and turned about `axis`.
    pub fn perturbation_move(&self, translation: &Vector3<f64>, axis: &Vector3<f64>) -> Pose {
        let turn = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(*axis),
            self.perturb_rotation_deg.to_radians(),
        );
        let tcp = Gripper::tcp();
        tcp * Pose::from_parts(Translation3::from(*translation), turn) * tcp.inverse()
    }

    /// The close rule's thresholds in a moving-object trial (see
    /// [`GraspTrialConfig::close_cost`]); its wait is [`GraspTrialConfig::settling`]'s.
    fn closes(&self, cost: f64, relative_speed: f64) -> bool {
        cost <= self.close_cost && relative_speed <= self.close_speed
    }

    /// The wait of [`GraspTrialConfig::close_window`] for a reach of control period `dt`.
    fn settling(&self, dt: f64) -> Settling {
        Settling {
            window: (self.close_window / dt).round() as usize,
            fall: self.close_fall,
            costs: std::collections::VecDeque::new(),
        }
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(m));
        if self.samples < 2 || self.samples > 1_000_000 {
            return bad(format!(
                "trial.samples = {} is out of 2 ..= 1000000",
                self.samples
            ));
        }
        if self.iterations == 0 || self.iterations > 1000 {
            return bad(format!(
                "trial.iterations = {} is out of 1 ..= 1000",
                self.iterations
            ));
        }
        if self.elites < 2 || self.elites > self.samples {
            return bad(format!(
                "trial.elites = {} must be in 2 ..= trial.samples ({})",
                self.elites, self.samples
            ));
        }
        for (name, v, hi) in [
            ("search_radius", self.search_radius, 2.0),
            ("pregrasp", self.pregrasp, 1.0),
            ("reach_seconds", self.reach_seconds, 600.0),
            ("settle_translation", self.settle_translation, 1.0),
            ("settle_rotation_deg", self.settle_rotation_deg, 180.0),
            ("perturb_translation", self.perturb_translation, 0.1),
            ("perturb_rotation_deg", self.perturb_rotation_deg, 90.0),
            ("refine_step", self.refine_step, 0.1),
            ("moving_seconds", self.moving_seconds, 600.0),
            ("close_cost", self.close_cost, 1.0),
            ("close_speed", self.close_speed, 1.0),
            ("close_window", self.close_window, 60.0),
            ("close_fall", self.close_fall, 1.0),
        ] {
            if !(v.is_finite() && v >= 0.0 && v <= hi) {
                return bad(format!("trial.{name} = {v} must be in [0, {hi}]"));
            }
        }
        if !nmf_mpc::valid_covariance(self.approach_covariance) {
            return bad(format!(
                "trial.approach_covariance = {} must be in (0, 100]",
                self.approach_covariance
            ));
        }
        if self.refine_steps > 100_000 || (self.refine_steps > 0 && self.refine_step == 0.0) {
            return bad(format!(
                "trial.refine_steps = {} must be in 0 ..= 100000, with trial.refine_step > 0",
                self.refine_steps
            ));
        }
        if self.close_window > 0.0 && self.close_fall == 0.0 {
            return bad(format!(
                "trial.close_fall must be positive with trial.close_window = {} s (a cost \
                 that fell less than 0 over it is one that rose)",
                self.close_window
            ));
        }
        if self.perturbations > 100 {
            return bad(format!(
                "trial.perturbations = {} is out of 0 ..= 100",
                self.perturbations
            ));
        }
        if self.search_radius == 0.0 || self.reach_seconds == 0.0 || self.moving_seconds == 0.0 {
            return bad(
                "trial.search_radius, trial.reach_seconds and trial.moving_seconds must be positive"
                    .into(),
            );
        }
        Ok(())
    }
}

/// Whether a reach has stopped closing in: the costs of its last `window` control steps.
struct Settling {
    window: usize,
    fall: f64,
    costs: std::collections::VecDeque<f64>,
}

impl Settling {
    /// Records this control step's cost; whether it fell less than `fall` over the last
    /// `window` steps (always, for a window of 0).
    fn stopped(&mut self, cost: f64) -> bool {
        self.costs.push_back(cost);
        if self.costs.len() > self.window + 1 {
            self.costs.pop_front();
        }
        self.window == 0 || (self.costs.len() > self.window && self.costs[0] - cost < self.fall)
    }
}

/// Where the grasp pose comes from.
pub enum GraspSource<'a> {
    /// Minimising the learned grasp cost of this embedded object over SE(3).
    Learned(&'a Embedded),
    /// The ground-truth grasp of the highest score the arm can reach.
    Oracle,
}

/// One grasp trial's record.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspTrial {
    pub index: usize,
    /// The object's world pose (at the start, for a moving object).
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub object_pose: Pose,
    /// The belt's velocity (m/s, world): zero for a static trial.
    pub velocity: [f64; 3],
    /// Why no grasp was tried: no grasp pose the arm can settle at was found. A failed
    /// trial.
    pub error: Option<String>,
    /// The grasp tried, its reach and its physics; none with an error.
    #[serde(flatten)]
    pub attempt: Option<GraspAttempt>,
}

impl GraspTrial {
    /// Held in physics.
    pub fn success(&self) -> bool {
        self.attempt.as_ref().is_some_and(|a| a.physics.success)
    }

    /// The physics outcome; none when no grasp was tried.
    pub fn outcome(&self) -> Option<Outcome> {
        self.attempt.as_ref().map(|a| a.physics.outcome)
    }
}

/// A tried grasp: the pose, the reach to it and the physics trial.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspAttempt {
    /// The chosen grasp (gripper frame, world) and its cost (learned: C = V̂ + w_c·[p̂ ≥
    /// τ]; oracle: the grasp's antipodal score).
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub target: Pose,
    pub target_cost: f64,
    /// The chosen pose's errors to the closest ground-truth grasp (TCP distance, m;
    /// rotation, degrees): how good the learned optimum is. In a moving-object trial the
    /// chosen pose is where the hand closes (learned) or the oracle's grasp then. The
    /// ground truth is the sampled draw and, beside it, the grasp along the chosen pose's
    /// own closing line when that passes the sampler's tests (the draw steps the approach
    /// about each grasp axis 45° apart; the family between its steps is as true).
    pub target_translation_error: f64,
    pub target_rotation_error_deg: f64,
    /// Whether the chosen pose, centred between the contacts along its closing line,
    /// passes the sampler's tests ([`nmf_grasp::GraspConfig::grasp_through`]).
    pub target_is_grasp: bool,
    /// Reaching: simulated seconds used, when the arm turned from the pre-grasp to the
    /// grasp, whether the settle thresholds (moving object: the close rule) were met, the
    /// pose reached (gripper frame, world) and its errors to the target.
    pub reach_seconds: f64,
    pub pregrasp_seconds: Option<f64>,
    pub settled: bool,
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub reached: Pose,
    pub reach_translation_error: f64,
    pub reach_rotation_error_deg: f64,
    /// The physics trial: the object resting where it was placed, the hand and the arm
    /// following the reach from home in physics, then closing at the reached pose.
    pub physics: TrialResult,
    /// The same trial with the reach moved so the reached pose is perturbed, and how many
    /// of those held.
    pub perturbations: Vec<Perturbation>,
    pub perturbations_held: usize,
}

/// One perturbed re-run of a trial's physics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Perturbation {
    /// The shift of the reached TCP (m) and the turn about it (a unit axis, degrees), both
    /// in the hand's frame at the reached pose.
    pub translation: [f64; 3],
    pub rotation_axis: [f64; 3],
    pub rotation_deg: f64,
    pub outcome: Outcome,
}

/// A reach from home: its joint positions at every control step (home first), the time
/// step, when it turned to the grasp, and whether it settled there.
struct Reach {
    path: Vec<Vec<f64>>,
    dt: f64,
    pregrasp_seconds: Option<f64>,
    settled: bool,
}

/// The hand is near a way-point of the reach — the pre-grasp, then the set-point moving
/// along the approach line — within this distance (m) and angle (degrees).
const NEAR_TRANSLATION: f64 = 0.01;
const NEAR_ROTATION_DEG: f64 = 10.0;

/// Arm spheres that pass this close (m) to the object's surface during a reach join the
/// physics as kinematic balls; the rest cannot touch it.
const ARM_MARGIN: f64 = 0.03;

/// The parallel-jaw hand is symmetric under a half turn about its approach axis: of a
/// grasp and its half-turned twin, the one closer in orientation to `hand`.
fn toward(grasp: &Pose, hand: &Pose) -> Pose {
    let twin = nmf_grasp::flipped(grasp);
    if rotation_angle(&twin.rotation, &hand.rotation)
        < rotation_angle(&grasp.rotation, &hand.rotation)
    {
        twin
    } else {
        *grasp
    }
}

/// The search's final estimate averages the last elites within this distance (m) and
/// angle (radians) of the cheapest: one goal's basin.
const BASIN_TRANSLATION: f64 = 0.02;
const BASIN_ROTATION: f64 = 0.35;

/// The mean of poses: of their positions, and the normalised sum of their quaternions
/// (each on the first one's hemisphere: the first is the cheapest elite); none for no
/// poses.
fn mean_pose(poses: &[Pose]) -> Option<Pose> {
    let first = poses.first()?.rotation.into_inner();
    let n = poses.len() as f64;
    let t = poses
        .iter()
        .map(|p| p.translation.vector)
        .sum::<Vector3<f64>>()
        / n;
    let q = poses
        .iter()
        .map(|p| {
            let q = p.rotation.into_inner();
            if q.dot(&first) < 0.0 { -q } else { q }
        })
        .fold(nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0), |a, b| a + b);
    Some(Pose::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Gradient descent on the learned grasp cost C = V̂ + w_c·[p̂ ≥ τ] from `start` (gripper,
/// world), `config.refine_steps` steps at most: each along −∇V̂ (a twist about the
/// gripper's origin, rotation scaled by a 0.1 m lever so both parts move the hand
/// alike), its length adapted — longer after a step that lowers C, halved (and not
/// taken) after one that does not, or that leaves the poses `clear` allows (gripper,
/// world: the hand off the table); so the collision indicator is never stepped into.
/// `collision` is (w_c, τ). The pose reached, its cost and the steps taken.
fn refine(
    field: &Embedded,
    object_pose: &Pose,
    start: &Pose,
    collision: (f64, f64),
    clear: &dyn Fn(&Pose) -> bool,
    config: &GraspTrialConfig,
) -> (Pose, f64, usize) {
    let cost_at = |g: &Pose| learned_cost(field, g, collision);
    let mut pose = object_pose.inverse() * start;
    let (mut cost, mut grad) = cost_at(&pose);
    let mut step = config.refine_step;
    let mut taken = 0;
    for _ in 0..config.refine_steps {
        let Some((down, turn, norm)) = descent(&grad) else {
            break;
        };
        if step < config.refine_step * 1e-3 {
            break;
        }
        let dt = down * (step / norm);
        let dw = turn * (step / norm / ROTATION_LEVER);
        let next = Pose::from_parts(
            Translation3::from(pose.translation.vector + dt),
            UnitQuaternion::from_scaled_axis(dw) * pose.rotation,
        );
        let lower = clear(&(object_pose * next))
            .then(|| cost_at(&next))
            .filter(|(c, _)| *c < cost);
        match lower {
            Some((c, g)) => {
                (pose, cost, grad) = (next, c, g);
                taken += 1;
                step = (step * 1.5).min(4.0 * config.refine_step);
            }
            None => step *= 0.5,
        }
    }
    (object_pose * pose, cost, taken)
}

/// The lever (m) that weighs a rotation against a translation of the hand in a descent
/// of the learned field: a turn of 1 rad moves as much as 0.1 m of translation.
pub(crate) const ROTATION_LEVER: f64 = 0.1;

/// The way down a twist gradient ([`learned_cost`]): minus its translation, minus its
/// rotation divided by [`ROTATION_LEVER`], and the norm of the two together (the
/// gradient's per metre of hand motion); `None` where it vanishes or is not finite.
pub(crate) fn descent(gradient: &[f32; 6]) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    let t = Vector3::new(gradient[0], gradient[1], gradient[2]).cast::<f64>();
    let w = Vector3::new(gradient[3], gradient[4], gradient[5]).cast::<f64>() / ROTATION_LEVER;
    let norm = (t.norm_squared() + w.norm_squared()).sqrt();
    (norm.is_finite() && norm > 0.0).then_some((-t, -w, norm))
}

/// The learned grasp cost C = V̂ + w_c·[p̂ ≥ τ] of gripper pose `g` (object frame;
/// `collision` = (w_c, τ)) and its gradient as a twist about the gripper's origin.
pub(crate) fn learned_cost(field: &Embedded, g: &Pose, collision: (f64, f64)) -> (f64, [f32; 6]) {
    let p = nmf_model::infer::pose9(g);
    let c = field.grasp_cost(&[p], collision.0 as f32, collision.1 as f32)[0];
    (
        f64::from(c.cost),
        nmf_model::infer::twist_gradient(&p, &c.gradient),
    )
}

/// Where local search on the learned grasp cost ends when it starts near a goal.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GoalBasin {
    /// The goal's index (the dataset manifest's `goals`).
    pub goal: usize,
    /// The cost C = V̂ + w_c·[p̂ ≥ τ] at the goal itself.
    pub goal_cost: f64,
    /// For each start: the local minimum's TCP distance (m) and rotation (degrees) to
    /// the goal (a grasp and its half-turned twin being one), and its cost.
    pub translation: Vec<f64>,
    pub rotation_deg: Vec<f64>,
    pub cost: Vec<f64>,
    /// The local minimum's TCP offset from the goal's, in the goal's gripper frame (m;
    /// +z: further along the approach, deeper into the grasp).
    pub offset: Vec<[f64; 3]>,
    /// Descent steps taken; 0: no step from the start lowered the cost within the hand's
    /// allowed poses (the collision term or a flat field walls it in).
    pub steps: Vec<usize>,
}

/// How far a start near a goal is put: its TCP moved this far (m) in a random
/// direction and turned this much (degrees) about a random axis through it.
pub const BASIN_START_TRANSLATION: f64 = 0.005;
pub const BASIN_START_ROTATION_DEG: f64 = 5.0;

/// The learned field's precision at its goals (issue [B2/7]): from `starts` poses about
/// each goal (object frame; see [`BASIN_START_TRANSLATION`]) that keep the open hand
/// clear of `object` and of the table (exact checks, the object at `object_pose` on the
/// table; one that does not is drawn again, at most 100 times), the local search of the
/// grasp trials ([`GraspTrialConfig::refine_steps`] steps of descent on C, `collision` =
/// (w_c, τ), the hand kept off the table) to a local minimum, and its distance to the
/// goal. A field sharp at its goals brings every start back onto them; a flat
/// basin leaves them where they began, a shifted one moves them away. Seeded, and the
/// same whatever the thread count.
#[allow(clippy::too_many_arguments)]
pub fn goal_basins(
    field: &Embedded,
    object: &nmf_core::Object,
    checker: &nmf_core::CollisionChecker,
    object_pose: &Pose,
    goals: &[Pose],
    collision: (f64, f64),
    config: &GraspTrialConfig,
    starts: usize,
    seed: u64,
) -> Vec<GoalBasin> {
    let off_table = |g: &Pose| !checker.hits_table_exact(g);
    goals
        .par_iter()
        .enumerate()
        .map(|(i, goal)| {
            let mut rng = ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(
                seed ^ nmf_core::seed::mix(i as u64),
            ));
            let mut basin = GoalBasin {
                goal: i,
                goal_cost: learned_cost(field, goal, collision).0,
                translation: Vec::with_capacity(starts),
                rotation_deg: Vec::with_capacity(starts),
                cost: Vec::with_capacity(starts),
                offset: Vec::with_capacity(starts),
                steps: Vec::with_capacity(starts),
            };
            let tcp = goal * Gripper::tcp();
            let mut draw = || {
                let shift = random_rotation(&mut rng) * Vector3::x() * BASIN_START_TRANSLATION;
                let axis = nalgebra::Unit::new_normalize(random_rotation(&mut rng) * Vector3::z());
                let turn =
                    UnitQuaternion::from_axis_angle(&axis, BASIN_START_ROTATION_DEG.to_radians());
                Translation3::from(shift) * tcp * turn * Gripper::tcp().inverse()
            };
            for _ in 0..starts {
                let Some(start) = (0..100).map(|_| draw()).find(|p| {
                    !checker.collides_exact(object, p)
                        && !checker.hits_table_exact(&(object_pose * p))
                }) else {
                    continue;
                };
                let world = object_pose * start;
                let (reached, cost, steps) =
                    refine(field, object_pose, &world, collision, &off_table, config);
                basin.steps.push(steps);
                let minimum = object_pose.inverse() * reached;
                let (t, r) = tcp_errors(&toward(goal, &minimum), &minimum);
                let local =
                    tcp.inverse() * Point3::from((minimum * Gripper::tcp()).translation.vector);
                basin.offset.push([local.x, local.y, local.z]);
                basin.translation.push(t);
                basin.rotation_deg.push(r);
                basin.cost.push(cost);
            }
            basin
        })
        .collect()
}

/// Errors between two gripper poses' TCPs: (translation m, rotation degrees).
fn tcp_errors(a: &Pose, b: &Pose) -> (f64, f64) {
    let (a, b) = (a * Gripper::tcp(), b * Gripper::tcp());
    (
        (a.translation.vector - b.translation.vector).norm(),
        rotation_angle(&a.rotation, &b.rotation).to_degrees(),
    )
}

impl Bench {
    /// Draws trial `index`'s object pose: a random place (the reach area) and yaw.
    fn draw_placement(&self, area: &crate::ReachConfig, rng: &mut ChaCha8Rng) -> Pose {
        let x = uniform(rng, area.place_x);
        let y = uniform(rng, area.place_y);
        let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        Translation3::new(x, y, 0.0)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * self.rest
    }

    /// An IK solution within the limits for the gripper pose, free of the collisions the
    /// controller's model sees (arm spheres — the gripper's included — vs the table, the
    /// arm's vs the object, self-collision): a pose the MPC can settle at.
    fn reachable(&self, gripper: &Pose, object_pose: &Pose) -> bool {
        self.reachable_skipping(gripper, object_pose, self.gripper_link)
    }

    /// Whether the arm can settle at the grasp `gripper` (turned to the twin the hand at
    /// home turns least to, as a trial aims at it) and, the hand's spheres counting
    /// against the object, at its pre-grasp `pregrasp` back along the approach: a grasp
    /// a trial's reach can come in to.
    fn approachable(&self, gripper: &Pose, object_pose: &Pose, pregrasp: f64) -> bool {
        let g = toward(gripper, &self.home_gripper());
        let pre = g * Translation3::new(0.0, 0.0, -pregrasp);
        self.reachable(&g, object_pose)
            && (pregrasp == 0.0 || self.reachable_skipping(&pre, object_pose, None))
    }

    /// [`Bench::reachable`], with the spheres of `skip_link` left out of the object
    /// check (none: the hand's count too, as on the way to a pre-grasp).
    fn reachable_skipping(
        &self,
        gripper: &Pose,
        object_pose: &Pose,
        skip_link: Option<usize>,
    ) -> bool {
        let r = self
            .robot
            .ik(&(gripper * Gripper::tcp()), self.robot.home(), &self.ik);
        if !r.success || !self.robot.within_limits(&r.q) {
            return false;
        }
        let mut spheres = nmf_robot::WorldSpheres::default();
        self.robot.world_frames(&r.q, &mut spheres);
        !(self.robot.self_collides(&mut spheres)
            || self
                .robot
                .hits_table(&mut spheres, nmf_core::TABLE_HEIGHT, None)
            || self
                .robot
                .hits_object(&mut spheres, object_pose, &self.grid, skip_link))
    }

    /// The learned grasp pose: cross-entropy search on C = V̂ + w_c·[p̂ ≥ τ] (poses
    /// whose hand reaches into the table excluded) among the poses the arm can come in to
    /// through their pre-grasps ([`Bench::approachable`]); the best pose seen, and its
    /// cost; none when no sampled pose of finite cost was within the arm's reach.
    fn search_grasp(
        &self,
        field: &Embedded,
        object_pose: &Pose,
        mpc: &Mppi,
        config: &GraspTrialConfig,
        rng: &mut ChaCha8Rng,
    ) -> Option<(Pose, f64)> {
        // The learned optimum is the learned fields' alone, in float32: the check on the
        // object's mesh and the fields' precision are the controller's
        // (`cost.grasp_geometry`, `cost.precision`).
        let task = GraspCost {
            geometry: None,
            precision: nmf_model::Precision::F32,
            ..self.grasp_cost(field, *object_pose, Vector3::zeros(), mpc.costs())
        };
        let checker = &self.checker;
        let approachable = |g: &Pose| self.approachable(g, object_pose, config.pregrasp);
        let centre = object_pose.translation.vector;
        let normal = |rng: &mut ChaCha8Rng| {
            // Box–Muller: one standard normal.
            let u: f64 = rng.random_range(f64::EPSILON..1.0);
            let v: f64 = rng.random_range(0.0..1.0);
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let mut mean_t = Vector3::zeros();
        let mut std_t = Vector3::repeat(config.search_radius / 2.0);
        let mut mean_r = UnitQuaternion::identity();
        let mut std_r = 0.0;
        let mut best: Option<(Pose, f64)> = None;
        // The last iteration's elites (TCP poses), cheapest first.
        let mut last_elites: Vec<Pose> = Vec::new();
        let mut costs = vec![0.0; config.samples];
        for iteration in 0..config.iterations {
            // TCP poses (world); the cost takes gripper poses.
            let tcps: Vec<Pose> = (0..config.samples)
                .map(|_| {
                    if iteration == 0 {
                        // Uniform in the ball and over orientations.
                        let dir = random_rotation(rng) * Vector3::x();
                        let r = config.search_radius * rng.random_range(0.0f64..1.0).cbrt();
                        Pose::from_parts(Translation3::from(centre + dir * r), random_rotation(rng))
                    } else {
                        let t = mean_t
                            + Vector3::new(
                                std_t.x * normal(rng),
                                std_t.y * normal(rng),
                                std_t.z * normal(rng),
                            );
                        let w = Vector3::new(normal(rng), normal(rng), normal(rng)) * std_r;
                        Pose::from_parts(
                            Translation3::from(centre + t),
                            UnitQuaternion::from_scaled_axis(w) * mean_r,
                        )
                    }
                })
                .collect();
            let grippers: Vec<Pose> = tcps.iter().map(|t| t * Gripper::tcp().inverse()).collect();
            task.evaluate(&grippers, &vec![0.0; grippers.len()], &mut costs);
            for (c, g) in costs.iter_mut().zip(&grippers) {
                if !c.is_finite() || checker.hits_table_fast(g) {
                    *c = f64::INFINITY;
                }
            }
            let mut order: Vec<usize> = (0..config.samples).collect();
            order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
            // Elites: the cheapest poses the arm can settle at (checked lazily, cheapest
            // first, at most four times the elite count: IK is the costly part).
            let chosen: Vec<usize> = order
                .iter()
                .take(4 * config.elites)
                .copied()
                .filter(|&i| costs[i].is_finite() && approachable(&grippers[i]))
                .take(config.elites)
                .collect();
            if let Some(&i) = chosen.first()
                && best.is_none_or(|b| costs[i] < b.1)
            {
                best = Some((grippers[i], costs[i]));
            }
            let elites: Vec<Pose> = chosen.iter().map(|&i| tcps[i]).collect();
            let Some(mean) = mean_pose(&elites).filter(|_| elites.len() >= 2) else {
                continue;
            };
            let n = elites.len() as f64;
            mean_t = mean.translation.vector - centre;
            let var = elites
                .iter()
                .map(|p| (p.translation.vector - centre - mean_t).map(|v| v * v))
                .sum::<Vector3<f64>>()
                / n;
            std_t = var.map(|v| v.sqrt().max(1e-3));
            mean_r = mean.rotation;
            let spread = elites
                .iter()
                .map(|p| rotation_angle(&p.rotation, &mean_r).powi(2))
                .sum::<f64>()
                / n;
            // Per-axis standard deviation of an isotropic rotation spread.
            std_r = (spread / 3.0).sqrt().max(0.01);
            last_elites = elites;
        }
        // The learned V̂ is flat (≈ 0) over a basin around each goal, so the best single
        // sample is anywhere in it; the centre of the last elites in the cheapest one's
        // basin is the better estimate of the goal, unless it costs more. (All elites'
        // mean could fall between two goals' basins.)
        let best = best?;
        let basin: Vec<Pose> = last_elites
            .iter()
            .filter(|p| {
                let cheapest = &last_elites[0];
                (p.translation.vector - cheapest.translation.vector).norm() < BASIN_TRANSLATION
                    && rotation_angle(&p.rotation, &cheapest.rotation) < BASIN_ROTATION
            })
            .copied()
            .collect();
        let mut c = [0.0];
        let start = match mean_pose(&basin) {
            Some(m) => {
                let mean = m * Gripper::tcp().inverse();
                task.evaluate(std::slice::from_ref(&mean), &[0.0], &mut c);
                if c[0].is_finite()
                    && !checker.hits_table_fast(&mean)
                    && c[0] <= best.1 + 0.005
                    && approachable(&mean)
                {
                    (mean, c[0])
                } else {
                    best
                }
            }
            None => best,
        };
        // Sampling ends near a minimum, not at it: descend the field from there.
        let (refined, cost, _) = refine(
            field,
            object_pose,
            &start.0,
            (task.collision_weight, task.threshold),
            &|g| !checker.hits_table_fast(g),
            config,
        );
        if cost < start.1 && approachable(&refined) {
            Some((refined, cost))
        } else {
            Some(start)
        }
    }

    /// The oracle's grasp: of the ground-truth grasps the arm can settle at (the
    /// pre-grasp too, with the hand clear of the object) and that hold in physics when the
    /// hand comes straight in from the pre-grasp (as `nmf grasps --physics` tests them: the
    /// ground truth is the set of grasps that work, as ACRONYM's are), one of the highest
    /// score (within 0.02 of the best), the one the hand at home turns least to; and its
    /// score.
    fn oracle_grasp(
        &self,
        object_pose: &Pose,
        pregrasp: f64,
        physics_object: &PhysicsObject,
        physics: &PhysicsConfig,
    ) -> Option<(Pose, f64)> {
        let home = self.home_gripper();
        let mut order: Vec<usize> = (0..self.grasps.len()).collect();
        order.sort_by(|&a, &b| self.grasp_scores[b].total_cmp(&self.grasp_scores[a]));
        let mut best: Option<(Pose, f64, f64)> = None;
        for i in order {
            let score = self.grasp_scores[i];
            if best.as_ref().is_some_and(|b| score < b.1 - 0.02) {
                break;
            }
            let g = toward(&(object_pose * self.grasps[i]), &home);
            let turn = rotation_angle(&g.rotation, &home.rotation);
            if best.as_ref().is_some_and(|b| turn >= b.2) {
                continue;
            }
            // Physics last: it costs a hundred IK solves.
            if self.approachable(&g, object_pose, pregrasp)
                && self.holds(i, pregrasp, physics_object, physics)
            {
                best = Some((g, score, turn));
            }
        }
        best.map(|(g, score, _)| (g, score))
    }

    /// Whether grasp `i` holds in physics with the object at rest and the hand straight in
    /// from `pregrasp` back; found once and kept.
    fn holds(
        &self,
        i: usize,
        pregrasp: f64,
        physics_object: &PhysicsObject,
        physics: &PhysicsConfig,
    ) -> bool {
        let mut cache = self.holds.lock().unwrap_or_else(|e| e.into_inner());
        let key = (pregrasp, physics.clone());
        if cache.key.as_ref() != Some(&key) {
            cache.key = Some(key);
            cache.verdicts = vec![None; self.grasps.len()];
        }
        *cache.verdicts[i].get_or_insert_with(|| {
            physics_object
                .straight_trial(&self.grasps[i], &self.rest, pregrasp, physics)
                .success
        })
    }

    /// The gripper's pose at the robot's home configuration.
    fn home_gripper(&self) -> Pose {
        self.robot.tcp(self.robot.home()) * Gripper::tcp().inverse()
    }

    /// Drives the arm from home to the pre-grasp, then along the approach line to
    /// `target` with pose-reaching MPPI, until it settles at `target` or the time is up.
    /// On the line the set-point moves from the pre-grasp to the grasp at
    /// `approach_speed` (m/s) while the hand keeps within [`NEAR_TRANSLATION`] and
    /// [`NEAR_ROTATION_DEG`] of it, so the hand comes in along its approach axis, as a
    /// Cartesian approach does, and not on whatever curve a controller aimed at the grasp
    /// itself would take past the object.
    ///
    /// A moving object (`motion`) carries the target, the pre-grasp and the line with
    /// it; the reach then ends by the close rule, within `trial.moving_seconds`.
    fn reach_grasp(
        &self,
        mpc: &mut Mppi,
        target: &Pose,
        object_pose: &Pose,
        motion: &Motion,
        config: &GraspTrialConfig,
        approach_speed: f64,
    ) -> Reach {
        let dt = mpc.config().dt;
        mpc.reset();
        let mut state = State {
            q: self.robot.home().to_vec(),
            qd: vec![0.0; self.robot.dof()],
        };
        let predicted = motion.predicted(mpc);
        let pre = target * Translation3::new(0.0, 0.0, -config.pregrasp);
        // Progress along the approach line (0: the pre-grasp, 1: the grasp); none before.
        let mut along = (config.pregrasp == 0.0).then_some(1.0);
        let advance = if config.pregrasp > 0.0 {
            approach_speed * dt / config.pregrasp
        } else {
            1.0
        };
        let mut pregrasp_seconds = along.map(|_| 0.0);
        let steps = (motion.seconds(config) / dt).ceil() as usize;
        let mut path = vec![state.q.clone()];
        let gripper = |q: &[f64]| self.robot.tcp(q) * Gripper::tcp().inverse();
        let set_point = |along: Option<f64>, t: f64| {
            motion.at(t)
                * match along {
                    None => pre,
                    Some(s) => nmf_core::se3::interpolate(&pre, target, s),
                }
        };
        let mut before = gripper(&state.q);
        let mut settling = config.settling(dt);
        for step in 0..steps {
            let t = step as f64 * dt;
            let task = PoseReaching {
                goals: vec![set_point(along, t)],
                velocity: predicted,
                rotation_weight: mpc.costs().reach_rotation,
            };
            // Until the pre-grasp the hand's spheres count against the object like the
            // arm's, so the reach goes around it; from there on the hand must come close,
            // and only the arm's count.
            let world = World {
                robot: &self.robot,
                object: Some((&self.grid, motion.at(t) * object_pose)),
                gripper_link: along.and(self.gripper_link),
            };
            if along.is_some() {
                mpc.set_covariance(config.approach_covariance)
                    .expect("trial.approach_covariance is validated");
            }
            let report = mpc.step(&world, &task as &dyn TaskCost, &state);
            self.integrate(&mut state, &report.action, dt);
            path.push(state.q.clone());
            let now = gripper(&state.q);
            let goal = set_point(along, t + dt);
            let (e, r) = tcp_errors(&now, &goal);
            if step % 100 == 0 {
                log::debug!(
                    "reach step {step}: {} {e:.4} m {r:.1} deg, best cost {:.3}",
                    match along {
                        None => "pre-grasp".to_string(),
                        Some(s) => format!("approach {s:.2}"),
                    },
                    report.best_cost
                );
            }
            let speed = motion.relative_speed(&before, &now, dt);
            before = now;
            match along {
                // On to the line once near the pre-grasp, or when half the time is gone
                // (a plan stalled short of the pre-grasp's orientation may still make it).
                None => {
                    let near = e <= NEAR_TRANSLATION && r <= NEAR_ROTATION_DEG;
                    if near || 2 * step >= steps {
                        along = Some(0.0);
                        pregrasp_seconds = Some((step + 1) as f64 * dt);
                    }
                }
                Some(s) if s < 1.0 => {
                    if e <= NEAR_TRANSLATION && r <= NEAR_ROTATION_DEG {
                        along = Some((s + advance).min(1.0));
                    }
                }
                Some(_) => {
                    let cost = nmf_core::step_length(&now, &goal);
                    let stopped = settling.stopped(cost);
                    let there = if motion.moving {
                        config.closes(cost, speed)
                    } else {
                        e <= config.settle_translation && r <= config.settle_rotation_deg
                    };
                    if there && stopped {
                        return Reach {
                            path,
                            dt,
                            pregrasp_seconds,
                            settled: true,
                        };
                    }
                }
            }
        }
        Reach {
            path,
            dt,
            pregrasp_seconds,
            settled: false,
        }
    }

    /// Drives the arm from home by MPPI on the learned grasp cost of the moving object
    /// itself (no target pose, no pre-grasp), until the close rule holds or
    /// `trial.moving_seconds` are up; the reach and the cost where it ended.
    fn reach_learned(
        &self,
        mpc: &mut Mppi,
        field: &Embedded,
        object_pose: &Pose,
        motion: &Motion,
        config: &GraspTrialConfig,
    ) -> (Reach, f64) {
        let dt = mpc.config().dt;
        mpc.reset();
        let mut state = State {
            q: self.robot.home().to_vec(),
            qd: vec![0.0; self.robot.dof()],
        };
        let costs = mpc.costs().clone();
        let controller = crate::Controller::Learned(field);
        let predicted = motion.predicted(mpc);
        let steps = (motion.seconds(config) / dt).ceil() as usize;
        let mut path = vec![state.q.clone()];
        let gripper = |q: &[f64]| self.robot.tcp(q) * Gripper::tcp().inverse();
        let mut before = gripper(&state.q);
        let mut cost = [f64::INFINITY];
        let mut settled = false;
        let mut settling = config.settling(dt);
        for step in 0..steps {
            let t = step as f64 * dt;
            // The robot loop's step: the hand's closeness to the object is the grasp
            // cost's to judge (the collision field's, and the mesh check's); the arm's
            // spheres count against it.
            let command = self.control(
                mpc,
                &controller,
                &state,
                &(motion.at(t) * object_pose),
                &predicted,
            );
            state.q.clone_from(&command.q);
            state.qd.clone_from(&command.qd);
            path.push(state.q.clone());
            let now = gripper(&state.q);
            self.grasp_cost(
                field,
                motion.at(t + dt) * object_pose,
                Vector3::zeros(),
                &costs,
            )
            .evaluate(std::slice::from_ref(&now), &[0.0], &mut cost);
            let speed = motion.relative_speed(&before, &now, dt);
            before = now;
            if step % 25 == 0 && log::log_enabled!(log::Level::Debug) {
                let local = (motion.at(t + dt) * object_pose).inverse() * now;
                let p = field.query(&[nmf_model::infer::pose9(&local)])[0];
                let tcp = (local * Gripper::tcp()).translation.vector;
                let axis = local.rotation * Vector3::z();
                log::debug!(
                    "learned reach step {step}: cost {:.4} (V {:.4}, p {:.3}), best {:.2}, \
                     relative speed {speed:.4} m/s, TCP in the object frame {:.3?}, \
                     approach axis {:.2?}",
                    cost[0],
                    p.path_length,
                    p.collision,
                    command.best_cost,
                    tcp.as_slice(),
                    axis.as_slice()
                );
            }
            let stopped = settling.stopped(cost[0]);
            if config.closes(cost[0], speed) && stopped {
                settled = true;
                break;
            }
        }
        (
            Reach {
                path,
                dt,
                pregrasp_seconds: None,
                settled,
            },
            cost[0],
        )
    }

    /// A reach as the approach of a physics trial: the hand at every control step, and
    /// the arm's spheres that come within [`ARM_MARGIN`] of the object (where it is then)
    /// on the way (the gripper's own spheres left out: the hand's boxes stand for them).
    fn approach(&self, reach: &Reach, object_pose: &Pose, motion: &Motion) -> Result<Approach> {
        let mut spheres = WorldSpheres::default();
        let centres: Vec<Vec<Point3<f64>>> = reach
            .path
            .iter()
            .map(|q| {
                self.robot.world_spheres(q, &mut spheres);
                spheres.centers().to_vec()
            })
            .collect();
        let model = self.robot.spheres();
        let skip = self.gripper_link.map_or(0..0, |l| model.range(l));
        let to_object: Vec<Pose> = (0..reach.path.len())
            .map(|k| (motion.at(k as f64 * reach.dt) * object_pose).inverse())
            .collect();
        let arm = (0..model.len())
            .filter(|i| !skip.contains(i))
            .filter(|&i| {
                centres.iter().zip(&to_object).any(|(c, to)| {
                    !self
                        .grid
                        .is_clear(&(to * c[i]), model.radius(i) + ARM_MARGIN)
                })
            })
            .map(|i| ArmSphere {
                radius: model.radius(i),
                centres: centres.iter().map(|c| c[i]).collect(),
            })
            .collect();
        let times = (0..reach.path.len()).map(|k| k as f64 * reach.dt).collect();
        let hand = reach
            .path
            .iter()
            .map(|q| self.robot.tcp(q) * Gripper::tcp().inverse())
            .collect();
        Approach::new(times, hand, arm)
    }

    /// The object's start pose and its motion: at rest at a random place (the reach
    /// area) and yaw, or for a moving-object trial riding a belt at a speed in
    /// `area.speed` in a direction that keeps it in the area for `trial.moving_seconds`.
    fn draw_motion(
        &self,
        mode: Mode,
        area: &crate::ReachConfig,
        config: &GraspTrialConfig,
        rng: &mut ChaCha8Rng,
        index: usize,
    ) -> Result<(Pose, Motion)> {
        if mode == Mode::Static {
            return Ok((self.draw_placement(area, rng), Motion::at_rest()));
        }
        for _ in 0..1000 {
            let pose = self.draw_placement(area, rng);
            let velocity = area.draw_velocity(rng);
            if area.keeps_inside(&pose.translation.vector, &velocity, config.moving_seconds) {
                return Ok((
                    pose,
                    Motion {
                        velocity,
                        moving: true,
                    },
                ));
            }
        }
        Err(Error::Episode(format!(
            "trial {index}: no belt direction keeps the object in reach.place_x/place_y for \
             trial.moving_seconds = {} s at reach.speed = {:?} (1000 draws)",
            config.moving_seconds, area.speed
        )))
    }

    /// Trial `index`'s own seeded stream, and the object's placement and motion drawn
    /// from it first.
    fn trial_start(
        &self,
        mode: Mode,
        area: &crate::ReachConfig,
        config: &GraspTrialConfig,
        seed: u64,
        index: usize,
    ) -> Result<(ChaCha8Rng, Pose, Motion)> {
        let mut rng = ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(
            seed ^ nmf_core::seed::mix(0x6772_6173_7000 + index as u64),
        ));
        let (object_pose, motion) = self.draw_motion(mode, area, config, &mut rng, index)?;
        Ok((rng, object_pose, motion))
    }

    /// The object's world pose where grasp trial `index` starts (what
    /// [`Bench::grasp_trial`] draws with the same arguments): a camera's view of it.
    pub fn trial_object_pose(
        &self,
        mode: Mode,
        area: &crate::ReachConfig,
        config: &GraspTrialConfig,
        seed: u64,
        index: usize,
    ) -> Result<Pose> {
        Ok(self.trial_start(mode, area, config, seed, index)?.1)
    }

    /// Runs grasp trial `index` (its own seeded stream): the object placed in `area`'s
    /// ranges (at rest, or on a belt: `mode`), the grasp from `source`, the reach by
    /// `mpc`, the `physics` trial. A trial in which no grasp could be chosen is a failed
    /// record with its reason, not an error.
    #[allow(clippy::too_many_arguments)]
    pub fn grasp_trial(
        &self,
        physics_object: &PhysicsObject,
        source: &GraspSource,
        mode: Mode,
        mpc: &mut Mppi,
        config: &GraspTrialConfig,
        area: &crate::ReachConfig,
        physics: &PhysicsConfig,
        seed: u64,
        index: usize,
    ) -> Result<GraspTrial> {
        config.validate()?;
        let (mut rng, object_pose, motion) = self.trial_start(mode, area, config, seed, index)?;
        let record = |error: Option<String>, attempt: Option<GraspAttempt>| GraspTrial {
            index,
            object_pose,
            velocity: motion.velocity.into(),
            error,
            attempt,
        };
        let reach_to = |mpc: &mut Mppi, target: &Pose| {
            self.reach_grasp(
                mpc,
                target,
                &object_pose,
                &motion,
                config,
                physics.approach_speed,
            )
        };
        // An object out of the arm's reach is a failed trial at once, not a search and
        // an IK pass over every grasp.
        if let Err(e) = self.check_reach(area, 0.0) {
            return Ok(record(Some(e.to_string()), None));
        }
        // The reach, the grasp it aimed at (at the start) and that grasp's cost; on a
        // moving object the learned cost has no target: the field itself drives the arm,
        // and where the hand closes is its choice.
        let (reach, target, target_cost) = match source {
            GraspSource::Learned(field) if motion.moving => {
                let (reach, cost) = self.reach_learned(mpc, field, &object_pose, &motion, config);
                (reach, None, cost)
            }
            GraspSource::Learned(field) => {
                let Some((g, cost)) = self.search_grasp(field, &object_pose, mpc, config, &mut rng)
                else {
                    return Ok(record(
                        Some(format!(
                            "the grasp search found no pose of finite cost the arm can settle \
                             at ({} iterations of {} poses)",
                            config.iterations, config.samples
                        )),
                        None,
                    ));
                };
                let target = toward(&g, &self.home_gripper());
                (reach_to(mpc, &target), Some(target), cost)
            }
            GraspSource::Oracle => {
                let Some((target, score)) =
                    self.oracle_grasp(&object_pose, config.pregrasp, physics_object, physics)
                else {
                    return Ok(record(
                        Some(format!(
                            "the arm reaches none of the {} grasps that hold in physics",
                            self.grasps.len()
                        )),
                        None,
                    ));
                };
                (reach_to(mpc, &target), Some(target), score)
            }
        };
        let approach = self.approach(&reach, &object_pose, &motion)?;
        let reached = *approach.grasp();
        let closes_at = motion.at(reach.seconds());
        // The object where the fingers close, the target there, and the closest
        // ground-truth grasp to it (either twin).
        let object_then = closes_at * object_pose;
        let target_then = target.map_or(reached, |t| closes_at * t);
        let through = self
            .grasp_config
            .grasp_through(
                &self.object,
                &self.grid,
                &self.checker,
                &self.rest,
                &(object_then.inverse() * target_then),
            )
            .map(|g| object_then * g.pose);
        let truth = self
            .grasps
            .iter()
            .map(|g| toward(&(object_then * g), &target_then))
            .chain(through)
            .min_by(|a, b| {
                nmf_core::step_length(&target_then, a)
                    .total_cmp(&nmf_core::step_length(&target_then, b))
            })
            .expect("a bench has grasps");
        let (tt, tr) = tcp_errors(&target_then, &truth);
        let (rt, rr) = tcp_errors(&reached, &target_then);
        // The perturbations draw from their own stream: their count leaves the trial's
        // placement, search and reach as they are.
        let deltas = config.perturbation_directions(nmf_core::seed::mix(
            seed ^ nmf_core::seed::mix(0x7065_7274_0000 + index as u64),
        ));
        let mut runs = vec![approach.clone()];
        for (t, axis) in &deltas {
            let m = config.perturbation_move(t, axis);
            runs.push(approach.moved(&(reached * m * reached.inverse())));
        }
        let mut results: Vec<TrialResult> = runs
            .par_iter()
            .map(|a| physics_object.trial_on_belt(a, &object_pose, &motion.velocity, physics))
            .collect();
        let physics = results.remove(0);
        let perturbations: Vec<Perturbation> = deltas
            .iter()
            .zip(&results)
            .map(|((t, axis), r)| Perturbation {
                translation: [t.x, t.y, t.z],
                rotation_axis: [axis.x, axis.y, axis.z],
                rotation_deg: config.perturb_rotation_deg,
                outcome: r.outcome,
            })
            .collect();
        Ok(record(
            None,
            Some(GraspAttempt {
                target: target_then,
                target_cost,
                target_translation_error: tt,
                target_rotation_error_deg: tr,
                target_is_grasp: through.is_some(),
                reach_seconds: reach.seconds(),
                pregrasp_seconds: reach.pregrasp_seconds,
                settled: reach.settled,
                reached,
                reach_translation_error: rt,
                reach_rotation_error_deg: rr,
                perturbations_held: results.iter().filter(|r| r.success).count(),
                physics,
                perturbations,
            }),
        ))
    }
}

/// How the object moves in a trial: at rest, or with a belt at `velocity`.
struct Motion {
    velocity: Vector3<f64>,
    moving: bool,
}

impl Motion {
    fn at_rest() -> Motion {
        Motion {
            velocity: Vector3::zeros(),
            moving: false,
        }
    }

    /// The object's displacement `t` seconds on (exactly the identity at rest).
    fn at(&self, t: f64) -> Translation3<f64> {
        Translation3::from(self.velocity * t)
    }

    /// The velocity the controller carries the object along its horizon with: the
    /// belt's, unless the costs do not predict motion.
    fn predicted(&self, mpc: &Mppi) -> Vector3<f64> {
        if mpc.costs().predict_motion {
            self.velocity
        } else {
            Vector3::zeros()
        }
    }

    /// The TCP's speed (m/s) relative to the object between two hand poses `dt` apart.
    fn relative_speed(&self, before: &Pose, now: &Pose, dt: f64) -> f64 {
        let (a, b) = (before * Gripper::tcp(), now * Gripper::tcp());
        ((b.translation.vector - a.translation.vector) / dt - self.velocity).norm()
    }

    /// The time a reach gets.
    fn seconds(&self, config: &GraspTrialConfig) -> f64 {
        if self.moving {
            config.moving_seconds
        } else {
            config.reach_seconds
        }
    }
}

impl Reach {
    /// Simulated seconds from home to the last step.
    fn seconds(&self) -> f64 {
        (self.path.len() - 1) as f64 * self.dt
    }
}

/// A run's success counts, with the 95 % interval of the rate, and how its trials ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspSummary {
    pub trials: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Wilson score interval of the success rate at 95 %.
    pub success_interval: [f64; 2],
    /// Trials in which no grasp was tried (see [`GraspTrial::error`]).
    pub no_grasp: usize,
    /// Trials by outcome (held, knocked, missed, dropped, slipped).
    pub held: usize,
    pub knocked: usize,
    pub missed: usize,
    pub dropped: usize,
    pub slipped: usize,
    /// Knocked trials whose object was carried up and held all the same.
    pub held_after_knock: usize,
    /// Held at the reached pose and at every perturbation of it.
    pub robust: usize,
    /// Perturbed runs that held, over all perturbed runs.
    pub perturbations_held: usize,
    pub perturbations: usize,
    /// Reaches that settled within the thresholds; reached poses where the open hand
    /// intersects the object as placed.
    pub settled: usize,
    pub grasp_collisions: usize,
    /// Median errors of the chosen poses to the closest ground-truth grasp (m, degrees;
    /// see [`GraspAttempt::target_translation_error`]), `None` without an attempt; and
    /// the chosen poses that are grasps themselves ([`GraspAttempt::target_is_grasp`]).
    #[serde(default)]
    pub target_translation_median: Option<f64>,
    #[serde(default)]
    pub target_rotation_median_deg: Option<f64>,
    #[serde(default)]
    pub target_grasps: usize,
}

pub fn summarise_grasps(trials: &[GraspTrial]) -> GraspSummary {
    let attempts: Vec<&GraspAttempt> = trials.iter().filter_map(|t| t.attempt.as_ref()).collect();
    let count = |f: &dyn Fn(&GraspAttempt) -> bool| attempts.iter().filter(|t| f(t)).count();
    let outcome = |o: Outcome| count(&|t| t.physics.outcome == o);
    let successes = count(&|t| t.physics.success);
    let median = |f: &dyn Fn(&GraspAttempt) -> f64| {
        let mut v: Vec<f64> = attempts.iter().map(|t| f(t)).collect();
        (!v.is_empty()).then(|| quantile(&mut v, 0.5))
    };
    GraspSummary {
        trials: trials.len(),
        successes,
        success_rate: successes as f64 / trials.len().max(1) as f64,
        success_interval: crate::summary::wilson_interval(successes, trials.len()),
        no_grasp: trials.len() - attempts.len(),
        held: outcome(Outcome::Held),
        knocked: outcome(Outcome::Knocked),
        missed: outcome(Outcome::Missed),
        dropped: outcome(Outcome::Dropped),
        slipped: outcome(Outcome::Slipped),
        held_after_knock: count(&|t| t.physics.carried && t.physics.knocked),
        robust: count(&|t| t.physics.success && t.perturbations_held == t.perturbations.len()),
        perturbations_held: attempts.iter().map(|t| t.perturbations_held).sum(),
        perturbations: attempts.iter().map(|t| t.perturbations.len()).sum(),
        settled: count(&|t| t.settled),
        grasp_collisions: count(&|t| t.physics.grasp_collision),
        target_translation_median: median(&|t| t.target_translation_error),
        target_rotation_median_deg: median(&|t| t.target_rotation_error_deg),
        target_grasps: count(&|t| t.target_is_grasp),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perturbations_move_the_tcp_by_their_size_and_repeat_with_their_seed() {
        let config = GraspTrialConfig {
            perturbations: 5,
            ..GraspTrialConfig::default()
        };
        let directions = config.perturbation_directions(7);
        assert_eq!(directions, config.perturbation_directions(7));
        assert_ne!(directions, config.perturbation_directions(8));
        assert_eq!(directions.len(), 5);
        let grasp =
            Pose::translation(0.3, -0.1, 0.2) * UnitQuaternion::from_euler_angles(0.4, -1.1, 2.0);
        for (t, axis) in &directions {
            let moved = grasp * config.perturbation_move(t, axis);
            let (dt, dr) = tcp_errors(&moved, &grasp);
            assert!((dt - config.perturb_translation).abs() < 1e-12, "{dt}");
            assert!((dr - config.perturb_rotation_deg).abs() < 1e-9, "{dr}");
        }
    }

    #[test]
    fn the_close_rule_waits_for_the_cost_to_stop_falling() {
        let config = GraspTrialConfig::default();
        assert!(!config.closes(0.006, 0.0), "above close_cost");
        assert!(!config.closes(0.004, 0.02), "too fast");
        assert!(config.closes(0.004, 0.0));
        let mut at_once = GraspTrialConfig {
            close_window: 0.0,
            ..config.clone()
        }
        .settling(0.02);
        assert!(at_once.stopped(0.004) && at_once.stopped(0.001));

        let waits = GraspTrialConfig {
            close_window: 0.1,
            close_fall: 0.0005,
            ..config
        };
        let mut settling = waits.settling(0.02);
        // Falling 0.2 mm a step (1 mm over the window of 5 steps) from 5 mm: not yet, ...
        let falling: Vec<bool> = (0..15)
            .map(|k| settling.stopped(0.005 - 0.0002 * k as f64))
            .collect();
        assert!(falling.iter().all(|c| !c), "{falling:?}");
        // ... and once it has fallen less than 0.5 mm over the last 5 steps.
        let floor: Vec<bool> = (0..6).map(|_| settling.stopped(0.002)).collect();
        assert_eq!(floor, [false, false, false, true, true, true]);
        // A cost that has not been watched for a whole window has not stopped.
        let mut fresh = waits.settling(0.02);
        assert!((0..5).all(|_| !fresh.stopped(0.001)) && fresh.stopped(0.001));
        assert!(
            GraspTrialConfig {
                close_window: f64::NAN,
                ..waits
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn the_hand_comes_in_along_its_approach_axis() {
        let bench = Bench::panda(nmf_core::Object::builtin("box_a").unwrap()).unwrap();
        let mut mpc = mppi(&bench);
        let config = GraspTrialConfig::default();
        let object_pose = Pose::translation(0.5, 0.1, 0.0) * bench.rest;
        let home = bench.home_gripper();
        // The best-scored grasp the arm reaches, its pre-grasp too.
        let mut order: Vec<usize> = (0..bench.grasps.len()).collect();
        order.sort_by(|&a, &b| bench.grasp_scores[b].total_cmp(&bench.grasp_scores[a]));
        let target = order
            .iter()
            .map(|&i| toward(&(object_pose * bench.grasps[i]), &home))
            .find(|g| bench.approachable(g, &object_pose, config.pregrasp))
            .unwrap();
        let speed = 0.05;
        let reach = bench.reach_grasp(
            &mut mpc,
            &target,
            &object_pose,
            &Motion::at_rest(),
            &config,
            speed,
        );
        assert!(reach.settled);
        let turned = reach.pregrasp_seconds.unwrap();
        // The set-point needs pregrasp / speed to travel the line.
        let seconds = (reach.path.len() - 1) as f64 * reach.dt;
        assert!(seconds - turned >= config.pregrasp / speed - 1e-9);
        // From the pre-grasp on, the TCP stays near the line from the pre-grasp's TCP to
        // the grasp's (an MPPI aimed at the grasp itself cuts the corner). (At the default
        // particle count: with 64 the hand's orientation wanders on the way.)
        let tcp = |g: &Pose| (g * Gripper::tcp()).translation.vector;
        let (a, b) = (
            tcp(&(target * Translation3::new(0.0, 0.0, -config.pregrasp))),
            tcp(&target),
        );
        let axis = (b - a).normalize();
        let first = (turned / reach.dt).round() as usize;
        // Each pose's distance from the line and how far along it (0 at the pre-grasp, 1
        // at the grasp) its TCP is.
        let length = (b - a).norm();
        let on_line: Vec<(f64, f64)> = reach.path[first..]
            .iter()
            .map(|q| {
                let p = tcp(&(bench.robot.tcp(q) * Gripper::tcp().inverse())) - a;
                let along = p.dot(&axis);
                ((p - axis * along).norm(), along / length)
            })
            .collect();
        // The turn onto the line starts up to NEAR_TRANSLATION off it (the pre-grasp's
        // tolerance) and may swing a little past that before the plan settles on it; the
        // last half of the line, where the fingers come to the object, keeps close to it.
        let widest = |closing: bool| {
            on_line
                .iter()
                .filter(|(_, s)| !closing || *s >= 0.5)
                .map(|(d, _)| *d)
                .fold(0.0, f64::max)
        };
        let (anywhere, last_half) = (widest(false), widest(true));
        assert!(
            anywhere < 1.5 * NEAR_TRANSLATION && last_half < 0.5 * NEAR_TRANSLATION,
            "{anywhere} m off the line, {last_half} m on its last half; turned at {turned} s \
             of {seconds} s"
        );
    }

    /// box_a and an untrained field embedded on it.
    fn untrained_box_a() -> (nmf_core::Object, Embedded) {
        let object = nmf_core::Object::builtin("box_a").unwrap();
        let field = nmf_model::ValueField::untrained(&nmf_model::ModelConfig::default(), 3)
            .embed_object(&object, 0)
            .unwrap();
        (object, field)
    }

    fn mppi(bench: &Bench) -> Mppi {
        Mppi::new(
            &bench.robot,
            &bench.acceleration_limits,
            nmf_mpc::MppiConfig {
                seed: 5,
                ..Default::default()
            },
            nmf_mpc::CostConfig::default(),
        )
        .unwrap()
    }

    /// Rolls a guide out from `state` as the controller's double integrator does; the
    /// gripper pose at the horizon's end.
    fn guided_end(bench: &Bench, mpc: &Mppi, state: &State, guide: &[f64]) -> Pose {
        let dof = bench.robot.dof();
        let (mut q, mut qd) = (state.q.clone(), state.qd.clone());
        for (t, dt) in mpc.config().step_lengths().iter().enumerate() {
            for j in 0..dof {
                qd[j] += guide[t * dof + j] * dt;
                q[j] += qd[j] * dt;
            }
        }
        bench.robot.tcp(&q) * Gripper::tcp().inverse()
    }

    #[test]
    fn the_guide_descends_the_learned_path_length_and_moves_with_the_object() {
        let (object, field) = untrained_box_a();
        let bench = Bench::panda(object).unwrap();
        let costs = nmf_mpc::CostConfig {
            guide_speed: 0.02,
            ..Default::default()
        };
        let mpc = Mppi::new(
            &bench.robot,
            &bench.acceleration_limits,
            nmf_mpc::MppiConfig::default(),
            costs,
        )
        .unwrap();
        let state = State {
            q: bench.robot.home().to_vec(),
            qd: vec![0.0; bench.robot.dof()],
        };
        let object_pose = Translation3::new(0.5, 0.05, 0.0) * bench.rest;
        let v = |g: &Pose| {
            let local = object_pose.inverse() * g;
            f64::from(field.query(&[nmf_model::infer::pose9(&local)])[0].path_length)
        };
        let start = bench.home_gripper();
        let still = bench.descent_guide(&field, &mpc, &state, &object_pose, &Vector3::zeros());
        assert_eq!(still.len(), mpc.config().horizon * bench.robot.dof());
        assert!(still.iter().all(|a| a.is_finite()));
        let end = guided_end(&bench, &mpc, &state, &still);
        let moved = (end.translation.vector - start.translation.vector).norm();
        assert!(moved > 0.005, "the hand moved {moved} m");
        assert!(
            v(&end) < v(&start) - 0.005,
            "V {} -> {}",
            v(&start),
            v(&end)
        );
        // On a belt, the same descent carried along: the hand ends further by about the
        // belt's travel over the horizon (less the 0.1 s the joints take to follow).
        let belt = Vector3::new(0.0, 0.05, 0.0);
        let carried = bench.descent_guide(&field, &mpc, &state, &object_pose, &belt);
        let shift = guided_end(&bench, &mpc, &state, &carried)
            .translation
            .vector
            - end.translation.vector;
        let travel = belt * mpc.config().step_lengths().iter().sum::<f64>();
        assert!(
            (shift - travel).norm() < 0.2 * travel.norm(),
            "{shift:?} against the belt's {travel:?}"
        );
    }

    #[test]
    fn the_grasp_cost_counts_the_hand_in_the_object_where_its_mesh_is_known() {
        let (object, field) = untrained_box_a();
        let bench = Bench::panda(object.clone()).unwrap();
        let checker = &bench.checker;
        // A ground-truth grasp (free) and the hand pushed 3 cm further in along its
        // approach axis (the palm into the box).
        let (free, deep) = bench
            .grasps
            .iter()
            .map(|g| (*g, g * Translation3::new(0.0, 0.0, 0.03)))
            .find(|(_, d)| checker.collides_exact(&object, d))
            .unwrap();
        assert!(!checker.collides_exact(&object, &free));
        // τ = 1: p̂ never reaches it, so only the mesh check can add w_c.
        let costs = nmf_mpc::CostConfig {
            grasp_threshold: 1.0,
            grasp_collision: 2.0,
            ..Default::default()
        };
        let extra = |costs: &nmf_mpc::CostConfig| {
            let task = bench.grasp_cost(&field, Pose::identity(), Vector3::zeros(), costs);
            let mut c = [0.0; 2];
            task.evaluate(&[free, deep], &[0.0, 0.0], &mut c);
            let v = field.query(&[
                nmf_model::infer::pose9(&free),
                nmf_model::infer::pose9(&deep),
            ]);
            [
                c[0] - f64::from(v[0].path_length),
                c[1] - f64::from(v[1].path_length),
            ]
        };
        assert_eq!(extra(&costs), [0.0, 2.0]);
        let learned_only = nmf_mpc::CostConfig {
            grasp_geometry: false,
            ..costs
        };
        assert_eq!(extra(&learned_only), [0.0, 0.0]);
    }

    #[test]
    fn a_trial_without_a_grasp_in_reach_is_a_failed_record() {
        let object = nmf_core::Object::builtin("box_a").unwrap();
        let mut bench = Bench::panda(object.clone()).unwrap();
        // A few grasps: the oracle tries every one it cannot reach.
        bench.grasps.truncate(20);
        bench.grasp_scores.truncate(20);
        let physics = PhysicsObject::new(&object).unwrap();
        let field = untrained_box_a().1;
        // The object placed 1.1 m out: beyond the arm's reach (0.86 m), inside the
        // reach bound, so the search and the oracle find nothing.
        let area = crate::ReachConfig {
            place_x: [1.1, 1.1],
            place_y: [0.0, 0.0],
            ..Default::default()
        };
        let config = GraspTrialConfig {
            samples: 50,
            iterations: 2,
            elites: 5,
            ..Default::default()
        };
        let mut mpc = mppi(&bench);
        let trials: Vec<GraspTrial> = [GraspSource::Learned(&field), GraspSource::Oracle]
            .iter()
            .map(|source| {
                bench
                    .grasp_trial(
                        &physics,
                        source,
                        Mode::Static,
                        &mut mpc,
                        &config,
                        &area,
                        &PhysicsConfig::default(),
                        1,
                        0,
                    )
                    .unwrap()
            })
            .collect();
        for t in &trials {
            assert!(t.attempt.is_none() && !t.success() && t.outcome().is_none());
            assert!(t.error.as_deref().is_some_and(|e| !e.is_empty()), "{t:?}");
        }
        let s = summarise_grasps(&trials);
        assert_eq!((s.trials, s.successes, s.no_grasp, s.held), (2, 0, 2, 0));
        let json = serde_json::to_value(&trials[0]).unwrap();
        assert!(
            json.get("target").is_none() && json["error"].is_string(),
            "{json}"
        );
        // 1.5 m out, past the reach bound: failed at once, saying why.
        let far = crate::ReachConfig {
            place_x: [1.5, 1.5],
            ..area
        };
        let t = bench
            .grasp_trial(
                &physics,
                &GraspSource::Oracle,
                Mode::Static,
                &mut mpc,
                &config,
                &far,
                &PhysicsConfig::default(),
                1,
                0,
            )
            .unwrap();
        assert!(t.error.unwrap().contains("no grasp can be reached"));
    }

    #[test]
    fn the_oracle_grasps_an_object_on_a_belt_closing_by_the_rule() {
        let object = nmf_core::Object::builtin("box_a").unwrap();
        let bench = Bench::panda(object.clone()).unwrap();
        let physics = PhysicsObject::new(&object).unwrap();
        let config = GraspTrialConfig {
            perturbations: 0,
            ..Default::default()
        };
        let area = crate::ReachConfig::default();
        let t = bench
            .grasp_trial(
                &physics,
                &GraspSource::Oracle,
                Mode::Dynamic,
                &mut mppi(&bench),
                &config,
                &area,
                &PhysicsConfig::default(),
                1,
                0,
            )
            .unwrap();
        let speed = Vector3::from(t.velocity).norm();
        assert!(
            t.velocity[2] == 0.0 && (area.speed[0]..=area.speed[1]).contains(&speed),
            "{t:?}"
        );
        let a = t.attempt.as_ref().unwrap();
        // The close rule ended the reach, not the time limit; the hand closed within
        // the rule's distance of the grasp as it moved.
        assert!(
            a.settled && a.reach_seconds < config.moving_seconds,
            "{a:?}"
        );
        assert!(a.reach_translation_error < 0.01, "{a:?}");
        // The object was carried on (the target is the grasp where it is then), and the
        // belt's motion is not a knock.
        let (start, then) = (
            t.object_pose.translation.vector,
            a.target.translation.vector,
        );
        assert!(
            (then - start).norm() > speed * a.reach_seconds * 0.5,
            "{start} {then}"
        );
        assert_eq!(a.physics.outcome, Outcome::Held, "{a:?}");
    }

    #[test]
    fn refinement_descends_the_field_and_stays_put_when_off() {
        let field = untrained_box_a().1;
        let object_pose = Pose::translation(0.5, 0.0, 0.06);
        let start = object_pose * Pose::translation(0.03, -0.02, 0.12);
        let cost = |g: &Pose| {
            let p = nmf_model::infer::pose9(&(object_pose.inverse() * g));
            f64::from(field.grasp_cost(&[p], 1.0, 0.25)[0].cost)
        };
        let config = GraspTrialConfig::default();
        let anywhere = |_: &Pose| true;
        let (refined, c, steps) = refine(
            &field,
            &object_pose,
            &start,
            (1.0, 0.25),
            &anywhere,
            &config,
        );
        assert!(
            (c - cost(&refined)).abs() < 1e-9,
            "{c} vs {}",
            cost(&refined)
        );
        assert!(c < cost(&start), "{c} vs {}", cost(&start));
        let off = GraspTrialConfig {
            refine_steps: 0,
            ..config
        };
        assert!(steps > 0);
        let (same, c0, none) = refine(&field, &object_pose, &start, (1.0, 0.25), &anywhere, &off);
        assert_eq!(none, 0);
        assert!((same.translation.vector - start.translation.vector).norm() < 1e-12);
        assert!((c0 - cost(&start)).abs() < 1e-9);
    }

    #[test]
    fn basin_starts_are_5_mm_and_5_degrees_off_and_the_search_only_lowers_the_cost() {
        let (object, field) = untrained_box_a();
        // A pose clear of the box and its half-turned twin (measured against the pose
        // too).
        let goal = Pose::translation(0.0, -0.3, 0.0);
        let goals = [goal, nmf_grasp::flipped(&goal)];
        let off = GraspTrialConfig {
            refine_steps: 0,
            ..GraspTrialConfig::default()
        };
        let checker = nmf_core::CollisionChecker::new(Gripper::default());
        let basins = |config: &GraspTrialConfig| {
            let lifted = Pose::translation(0.0, 0.0, 1.0);
            goal_basins(
                &field,
                &object,
                &checker,
                &lifted,
                &goals,
                (1.0, 0.25),
                config,
                5,
                7,
            )
        };
        let still = basins(&off);
        assert_eq!(still.len(), 2);
        for b in &still {
            assert_eq!(b.translation.len(), 5);
            for (t, r) in b.translation.iter().zip(&b.rotation_deg) {
                assert!((t - BASIN_START_TRANSLATION).abs() < 1e-9, "{t}");
                assert!((r - BASIN_START_ROTATION_DEG).abs() < 1e-6, "{r}");
            }
        }
        let searched = basins(&GraspTrialConfig::default());
        assert_eq!(searched, basins(&GraspTrialConfig::default()));
        for (s, b) in searched.iter().zip(&still) {
            for (after, before) in s.cost.iter().zip(&b.cost) {
                assert!(after <= before, "{after} > {before}");
            }
        }
    }
}

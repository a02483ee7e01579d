//! Cost terms. The task term (learned grasp cost, or the oracle's pose reaching) is a
//! [`TaskCost`], evaluated for a whole batch of gripper poses at once so the model runs
//! batched; the others are per state.

use nalgebra::{Matrix6, Translation3, Vector3};
use nmf_core::{CollisionChecker, Gripper, Object, Pose, SdfGrid};
use nmf_model::Embedded;
use nmf_model::infer::pose9;
use nmf_robot::{Robot, WorldSpheres};
use rayon::prelude::*;

use crate::CostConfig;

/// A cost of gripper poses (the hand frame, world coordinates): lower is better.
pub trait TaskCost: Sync {
    /// Writes the cost of every pose into `out` (same length); `times[i]` is how far
    /// ahead (s) pose `i` lies in the horizon, so a moving target can be taken where it
    /// will be then. May write NaN or ∞; the controller discards such samples.
    fn evaluate(&self, gripper_poses: &[Pose], times: &[f64], out: &mut [f64]);
}

/// `pose` carried `t` seconds along at the world velocity `velocity`.
fn moved(pose: &Pose, velocity: &Vector3<f64>, t: f64) -> Pose {
    Translation3::from(velocity * t) * pose
}

/// The object's shape, where the controller knows it (its mesh, its grid, and the
/// gripper's collision model), for the hand–object check inside [`GraspCost`].
#[derive(Clone, Copy)]
pub struct ObjectGeometry<'a> {
    pub object: &'a Object,
    /// `object`'s signed-distance grid (object frame).
    pub grid: &'a SdfGrid,
    pub checker: &'a CollisionChecker,
}

/// The grasp cost of the learned fields, C = V̂ + w_c·[hand in collision], of the gripper
/// pose in the object frame — the object's pose as observed at this control step,
/// carried along the horizon at its observed velocity. The hand is in collision where
/// p̂ ≥ τ, and, when the object's `geometry` is given, also where the exact check (the
/// one that labels the collision field's data) finds the open hand touching the object.
pub struct GraspCost<'a> {
    pub field: &'a Embedded,
    /// The object's pose in the world.
    pub object_pose: Pose,
    /// Its velocity in the world (m/s; zero: static, or motion not predicted).
    pub velocity: Vector3<f64>,
    pub collision_weight: f64,
    pub threshold: f64,
    pub geometry: Option<ObjectGeometry<'a>>,
    /// The fields' arithmetic ([`nmf_model::Embedded::query_in`]).
    pub precision: nmf_model::Precision,
}

impl GraspCost<'_> {
    /// Whether the exact check on the object's `geometry` finds the open hand at `pose`
    /// (gripper frame in the object frame) touching the object; never without geometry.
    fn touches(&self, pose: &Pose) -> bool {
        self.geometry
            .is_some_and(|g| g.checker.collides(g.object, g.grid, pose))
    }
}

impl TaskCost for GraspCost<'_> {
    fn evaluate(&self, gripper_poses: &[Pose], times: &[f64], out: &mut [f64]) {
        let (local, poses): (Vec<Pose>, Vec<[f32; 9]>) = gripper_poses
            .par_iter()
            .zip(times)
            .map(|(g, &t)| {
                let local = moved(&self.object_pose, &self.velocity, t).inverse() * g;
                (local, pose9(&local))
            })
            .unzip();
        let predictions = self.field.query_in(&poses, self.precision);
        out.par_iter_mut()
            .zip(&local)
            .zip(&predictions)
            .for_each(|((o, pose), p)| {
                // The exact check only where the field does not already say collision.
                let hit = f64::from(p.collision) >= self.threshold || self.touches(pose);
                *o = f64::from(p.path_length) + if hit { self.collision_weight } else { 0.0 };
            });
    }
}

/// Pose reaching (the oracle): the mean keypoint distance to the nearest of `goals`
/// (world frame), its rotation part weighted by `rotation_weight`: the translation of
/// the TCP plus `rotation_weight` × (keypoint distance with the TCPs made to coincide).
pub struct PoseReaching {
    pub goals: Vec<Pose>,
    /// The goals' velocity in the world (m/s), as [`GraspCost::velocity`].
    pub velocity: Vector3<f64>,
    pub rotation_weight: f64,
}

impl PoseReaching {
    /// The cost of one pose against one goal.
    pub fn distance(&self, pose: &Pose, goal: &Pose) -> f64 {
        let tcp = Gripper::tcp();
        let (a, b) = (pose * tcp, goal * tcp);
        let translation = (a.translation.vector - b.translation.vector).norm();
        // Rotation part: keypoints about a common TCP.
        let aligned = Pose::from_parts(b.translation, a.rotation) * tcp.inverse();
        translation + self.rotation_weight * nmf_core::step_length(&aligned, goal)
    }
}

impl TaskCost for PoseReaching {
    fn evaluate(&self, gripper_poses: &[Pose], times: &[f64], out: &mut [f64]) {
        for ((o, p), &t) in out.iter_mut().zip(gripper_poses).zip(times) {
            *o = self
                .goals
                .iter()
                .map(|g| self.distance(p, &moved(g, &self.velocity, t)))
                .fold(f64::INFINITY, f64::min);
        }
    }
}

/// What the per-state terms need to know of the world.
pub struct World<'a> {
    pub robot: &'a Robot,
    /// The object's signed-distance grid and pose (world), if collision with it counts.
    pub object: Option<(&'a SdfGrid, Pose)>,
    /// Link whose spheres are left out of the object check (the gripper, whose contact
    /// with the object the learned field judges).
    pub gripper_link: Option<usize>,
}

/// Stop and joint-limit cost of one state; `remaining` is the horizon time after it.
pub(crate) fn state_cost(
    robot: &Robot,
    acceleration_limits: &[f64],
    config: &CostConfig,
    q: &[f64],
    qd: &[f64],
    remaining: f64,
) -> f64 {
    let mut stop = 0.0;
    let mut limits = 0.0;
    for (j, joint) in robot.joints().iter().enumerate() {
        let can_stop = config.stop_deceleration * acceleration_limits[j] * remaining;
        stop += (qd[j].abs() - can_stop).max(0.0).powi(2);
        let lo = joint.lower + config.limit_margin;
        let hi = joint.upper - config.limit_margin;
        limits += (q[j] - hi).max(0.0) + (lo - q[j]).max(0.0);
        limits += (qd[j].abs() - config.velocity_fraction * joint.velocity).max(0.0);
    }
    config.stop * stop + config.joint_limits * limits
}

/// Self-collision, world collision and manipulability cost of one configuration, and the
/// gripper pose (world) there. `spheres` is scratch.
pub(crate) fn configuration_cost(
    world: &World,
    config: &CostConfig,
    q: &[f64],
    spheres: &mut WorldSpheres,
) -> (f64, Pose) {
    // One pass of forward kinematics gives the spheres, the TCP and the Jacobian (for
    // manipulability, skipped when the term is off).
    let spheres_needed = config.self_collision > 0.0 || config.world_collision > 0.0;
    let robot = world.robot;
    let mut cost = 0.0;
    if spheres_needed {
        robot.world_frames(q, spheres);
        if config.self_collision > 0.0 && robot.self_collides(spheres) {
            cost += config.self_collision;
        }
        if config.world_collision > 0.0 {
            let table = robot.hits_table(spheres, nmf_core::TABLE_HEIGHT, None);
            let object = world.object.as_ref().is_some_and(|(grid, pose)| {
                robot.hits_object(spheres, pose, grid, world.gripper_link)
            });
            if table || object {
                cost += config.world_collision;
            }
        }
    }
    let (tcp, jac) = match (spheres_needed, config.manipulability > 0.0) {
        (true, true) => {
            let (t, j) = robot.tcp_and_jacobian_of(spheres);
            (t, Some(j))
        }
        (true, false) => (robot.tcp_of(spheres), None),
        (false, true) => {
            let (t, j) = robot.tcp_and_jacobian(q);
            (t, Some(j))
        }
        (false, false) => (robot.tcp(q), None),
    };
    let gripper = tcp * Gripper::tcp().inverse();
    if let Some(jac) = jac {
        let jjt: Matrix6<f64> = &jac * jac.transpose();
        let m = jjt.determinant().max(0.0).sqrt();
        let t = config.manipulability_threshold;
        if t > 0.0 && m < t {
            cost += config.manipulability * (t - m) / t;
        }
    }
    (cost, gripper)
}

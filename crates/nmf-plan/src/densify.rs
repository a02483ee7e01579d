//! From a planned SE(3) path to a robot trajectory with path-length labels.

use nmf_core::check::{self, OutOfRange};
use nmf_core::se3::interpolate;
use nmf_core::{Gripper, Pose, remaining_path_lengths, step_length};
use nmf_robot::{IkOptions, Robot, Sweep, WorldSpheres};
use serde::{Deserialize, Serialize};

use crate::Scene;

/// Densification settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct DensifyConfig {
    /// Largest keypoint distance between IK waypoints along the planned path (m).
    pub waypoint_spacing: f64,
    /// Largest joint change between dense waypoints (rad).
    pub max_joint_step: f64,
    /// Largest joint change between consecutive IK solutions before it counts as a jump to
    /// another IK branch, and the attempt is rejected (rad).
    pub max_ik_jump: f64,
    /// Trajectories whose start has a longer remaining path are dropped (paper: phi = 1.0 m).
    pub phi: f64,
    /// The motion between dense waypoints is checked too, at joint-space steps small enough
    /// that no point of the gripper and no arm sphere's centre moves more than this (m): a
    /// collision between two checks reaches at most half of it into the object.
    pub motion_resolution: f64,
}

impl Default for DensifyConfig {
    fn default() -> Self {
        DensifyConfig {
            waypoint_spacing: 0.05,
            max_joint_step: 0.05,
            max_ik_jump: 0.5,
            phi: 1.0,
            motion_resolution: 0.002,
        }
    }
}

impl DensifyConfig {
    /// Checks every value's range ([`densify`] takes a checked configuration: a zero
    /// spacing would cut an edge without end).
    pub fn validate(&self) -> Result<(), OutOfRange> {
        let positive = |v: f64| v > 0.0;
        check::real(
            "densify.waypoint_spacing",
            self.waypoint_spacing,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        check::real(
            "densify.max_joint_step",
            self.max_joint_step,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        check::real(
            "densify.max_ik_jump",
            self.max_ik_jump,
            positive,
            "(0, inf)",
        )?;
        check::real("densify.phi", self.phi, positive, "(0, inf)")?;
        check::real(
            "densify.motion_resolution",
            self.motion_resolution,
            |v| (1e-4..=1.0).contains(&v),
            "[0.0001, 1]",
        )
    }
}

/// A robot trajectory ending at a grasp.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// Dense joint configurations, start first.
    pub joints: Vec<Vec<f64>>,
    /// The gripper pose of each, in the object frame.
    pub poses: Vec<Pose>,
    /// Remaining path length of each (paper eq. 1); the last is 0.
    pub remaining: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DensifyFailure {
    #[error("no IK solution at waypoint {0}")]
    Ik(usize),
    #[error("the IK solution jumps at waypoint {0}")]
    Jump(usize),
    #[error("collision at dense waypoint {0}")]
    Collision(usize),
    #[error("collision on the way from dense waypoint {0} to the next")]
    MotionCollision(usize),
    #[error("the start's path length {0:.3} exceeds phi")]
    TooLong(f64),
    /// The configuration is out of range ([`DensifyConfig::validate`]).
    #[error(transparent)]
    Config(#[from] OutOfRange),
}

/// The arm configuration at a goal (world frame): IK from the robot's home with `ik`'s
/// restarts, and the arm there clear of itself, the table and the object as [`densify`]
/// checks every waypoint (else no trajectory could end at the goal). Solve it once per
/// goal and pass it to [`densify`] for every trajectory to that goal, so all of them end
/// in the same arm configuration.
pub fn goal_configuration(
    goal: &Pose,
    scene: &Scene,
    robot: &Robot,
    ik: &IkOptions,
) -> Option<Vec<f64>> {
    let r = robot.ik(&(goal * Gripper::tcp()), robot.home(), ik);
    let mut world = WorldSpheres::default();
    let gripper_link = robot.link_index("nmf_gripper");
    (r.success && is_clear(&r.q, scene, robot, gripper_link, &mut world).1).then_some(r.q)
}

/// The gripper pose (world) at arm configuration `q`, and whether it is clear: the
/// gripper exactly, via the scene; the rest of the arm as spheres against itself, the
/// table and the object, but for `gripper_link`'s (`world` is the spheres' scratch
/// space; the checks place only the links they come close with, [`Robot::place_all`] the
/// rest).
fn is_clear(
    q: &[f64],
    scene: &Scene,
    robot: &Robot,
    gripper_link: Option<usize>,
    world: &mut WorldSpheres,
) -> (Pose, bool) {
    let gripper = gripper_at(q, robot, world);
    (
        gripper,
        clear_at(&gripper, scene, robot, gripper_link, world),
    )
}

/// The joint frames at `q` in `world`, and the gripper pose (world) there.
fn gripper_at(q: &[f64], robot: &Robot, world: &mut WorldSpheres) -> Pose {
    robot.world_frames(q, world);
    robot.tcp_of(world) * Gripper::tcp().inverse()
}

/// [`is_clear`]'s verdict on the configuration of `world`, with the gripper at `gripper`.
fn clear_at(
    gripper: &Pose,
    scene: &Scene,
    robot: &Robot,
    gripper_link: Option<usize>,
    world: &mut WorldSpheres,
) -> bool {
    scene.is_clear(gripper)
        && !robot.self_collides(world)
        && !robot.hits_table(world, nmf_core::TABLE_HEIGHT, gripper_link)
        && !robot.hits_object(world, scene.object_pose(), scene.grid(), gripper_link)
}

/// IK along `path` (world frame, start first) from the goal backwards — the goal's
/// waypoint seeded with `goal_q` (see [`goal_configuration`]), each earlier one with the
/// solution after it, without restarts so that the arm moves continuously — then joint
/// interpolation, FK, a collision check of every dense waypoint (gripper: exact, via the
/// scene; the rest of the arm: spheres against itself, the table and the object), and
/// the remaining path length of every dense waypoint.
pub fn densify(
    path: &[Pose],
    goal_q: &[f64],
    scene: &Scene,
    robot: &Robot,
    ik: &IkOptions,
    config: &DensifyConfig,
) -> Result<Trajectory, DensifyFailure> {
    config.validate()?;
    let tcp = Gripper::tcp();
    let waypoints = subdivide(path, config.waypoint_spacing);
    let follow = IkOptions {
        restarts: 0,
        ..ik.clone()
    };
    let mut solutions: Vec<Vec<f64>> = Vec::with_capacity(waypoints.len());
    let mut seed = goal_q.to_vec();
    for (i, w) in waypoints.iter().enumerate().rev() {
        let r = robot.ik(&(w * tcp), &seed, &follow);
        if !r.success {
            return Err(DensifyFailure::Ik(i));
        }
        if seed
            .iter()
            .zip(&r.q)
            .any(|(a, b)| (a - b).abs() > config.max_ik_jump)
        {
            return Err(DensifyFailure::Jump(i));
        }
        seed.clone_from(&r.q);
        solutions.push(r.q);
    }
    solutions.reverse();
    let mut joints = vec![solutions[0].clone()];
    for pair in solutions.windows(2) {
        let largest = pair[0]
            .iter()
            .zip(&pair[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let steps = (largest / config.max_joint_step).ceil().max(1.0) as usize;
        for s in 1..=steps {
            let t = s as f64 / steps as f64;
            joints.push(
                pair[0]
                    .iter()
                    .zip(&pair[1])
                    .map(|(a, b)| a + (b - a) * t)
                    .collect(),
            );
        }
    }
    let reach = {
        let b = scene.checker().gripper().bounding_sphere();
        (b.center, b.radius)
    };
    let gripper_link = robot.link_index("nmf_gripper");
    let check =
        |q: &[f64], world: &mut WorldSpheres| is_clear(q, scene, robot, gripper_link, world);
    // The gripper's bounding ball in the TCP frame, for how far it moves.
    let ball = {
        let b = scene.checker().gripper().bounding_sphere();
        (
            Gripper::tcp().inverse() * nalgebra::Point3::from(b.center),
            b.radius,
        )
    };
    let mut bounds = Sweep::default();
    // The share of the motion of `bounds`, up to `cap` — from the configuration of
    // `world`, which lies on it, with the gripper at `gripper` — over which [`is_clear`]
    // certainly clears every configuration (`rate`: how far the gripper's bounding ball
    // moves over the motion); 0 for none. A configuration it covers needs no check: the
    // motion's verdict is the same without it.
    let share = |gripper: &Pose, world: &mut WorldSpheres, bounds: &Sweep, rate: f64, cap: f64| {
        let hand = nmf_core::collision::share(scene.clearance(gripper, cap * rate), rate);
        if hand <= 0.0 {
            return 0.0;
        }
        robot.clearance(
            world,
            nmf_core::TABLE_HEIGHT,
            scene.object_pose(),
            scene.grid(),
            gripper_link,
            bounds,
            hand.min(cap),
        )
    };
    // The arm's spheres at this waypoint and at the one before (swapped, not copied).
    let (mut world, mut last_world) = (WorldSpheres::default(), WorldSpheres::default());
    let mut between = WorldSpheres::default();
    let mut mid = Vec::with_capacity(robot.dof());
    let mut poses = Vec::with_capacity(joints.len());
    let mut last_gripper: Option<Pose> = None;
    for (i, q) in joints.iter().enumerate() {
        let (gripper, clear) = check(q, &mut world);
        if !clear {
            return Err(DensifyFailure::Collision(i));
        }
        // Every sphere, for the largest move to the next waypoint; the motion's samples
        // between need only the spheres their checks place.
        robot.place_all(&mut world);
        if let Some(last) = &last_gripper {
            let gripper_moved = sweep(last, &gripper, reach);
            let moved = gripper_moved.max(largest_move(last_world.centers(), world.centers()));
            let steps = (moved / config.motion_resolution).ceil() as usize;
            // The samples at s / steps of the motion, but those a clearance covers: the
            // waypoints' at its ends, and each checked sample's ahead of it.
            if steps > 1 {
                robot.sweep(&joints[i - 1], q, &last_world, &world, &mut bounds);
                let rate = robot.tip_rate(&bounds, &ball.0, ball.1, gripper_moved);
                let from_start = share(last, &mut last_world, &bounds, rate, 1.0);
                let mut from_end = None;
                let at = |s: usize| s as f64 / steps as f64;
                let sample = |t: f64, mid: &mut Vec<f64>| {
                    mid.clear();
                    mid.extend(joints[i - 1].iter().zip(q).map(|(a, b)| a + (b - a) * t));
                };
                // Tests run with debug assertions: there every sample a clearance covers
                // is checked as well, and must be clear.
                let covered = |s: usize, mid: &mut Vec<f64>, between: &mut WorldSpheres| {
                    if cfg!(debug_assertions) {
                        sample(at(s), mid);
                        assert!(check(mid, between).1, "a covered sample collides");
                    }
                };
                let mut s = 1;
                while s < steps {
                    let t = at(s);
                    let ahead = if t < from_start {
                        covered(s, &mut mid, &mut between);
                        from_start - t
                    } else {
                        let end = *from_end
                            .get_or_insert_with(|| share(&gripper, &mut world, &bounds, rate, 1.0));
                        if 1.0 - t < end {
                            (s..steps).for_each(|s| covered(s, &mut mid, &mut between));
                            break;
                        }
                        sample(t, &mut mid);
                        let g = gripper_at(&mid, robot, &mut between);
                        let ahead = share(&g, &mut between, &bounds, rate, 1.0 - t);
                        if ahead <= 0.0 && !clear_at(&g, scene, robot, gripper_link, &mut between) {
                            return Err(DensifyFailure::MotionCollision(i - 1));
                        }
                        ahead
                    };
                    // The next sample past what this one covers.
                    s += 1;
                    while s < steps && at(s) - t < ahead {
                        covered(s, &mut mid, &mut between);
                        s += 1;
                    }
                }
            }
        }
        last_gripper = Some(gripper);
        std::mem::swap(&mut world, &mut last_world);
        poses.push(scene.to_object(&gripper));
    }
    let remaining = remaining_path_lengths(&poses);
    if remaining[0] > config.phi {
        return Err(DensifyFailure::TooLong(remaining[0]));
    }
    Ok(Trajectory {
        joints,
        poses,
        remaining,
    })
}

/// The farthest any point of a body within the sphere `reach` (centre in the body frame,
/// radius) moves from pose `a` to pose `b`: the centre's shift plus the chord its
/// radius sweeps. (Exact at the ends; along a joint-space line between close
/// configurations the motion is near enough to rigid and straight.)
fn sweep(a: &Pose, b: &Pose, reach: ([f64; 3], f64)) -> f64 {
    let c = nalgebra::Point3::from(reach.0);
    let turn = nmf_core::se3::rotation_angle(&a.rotation, &b.rotation);
    (a * c - b * c).norm() + 2.0 * reach.1 * (turn / 2.0).sin()
}

/// The largest distance between corresponding points.
fn largest_move(a: &[nalgebra::Point3<f64>], b: &[nalgebra::Point3<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}

/// The path with every edge cut into pieces no longer than `spacing`.
fn subdivide(path: &[Pose], spacing: f64) -> Vec<Pose> {
    let mut out = vec![path[0]];
    for pair in path.windows(2) {
        let n = (step_length(&pair[0], &pair[1]) / spacing).ceil().max(1.0) as usize;
        out.extend((1..=n).map(|i| interpolate(&pair[0], &pair[1], i as f64 / n as f64)));
    }
    out
}

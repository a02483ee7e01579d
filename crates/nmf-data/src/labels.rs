//! Collision-label samples: poses near the object labelled with the exact gripper–object
//! check, drawn to a configured class balance.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use nmf_core::check::{self, OutOfRange};
use nmf_core::se3::random_rotation;
use nmf_core::{CollisionChecker, Gripper, Object, Pose};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of the collision-label samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionLabelConfig {
    /// Poses labelled with the exact gripper-object collision check per trajectory slot.
    pub per_trajectory: usize,
    /// Share of colliding poses among them (class balance).
    pub positive_fraction: f64,
    /// Standard deviation of the translation perturbation of waypoints and grasps (m).
    pub translation_sigma: f64,
    /// Standard deviation of their rotation perturbation about the TCP (rad).
    pub rotation_sigma: f64,
    /// Uniform poses: TCPs in the object's bounding box grown by this much (m).
    pub margin: f64,
    /// Draws per wanted pose before a slot settles for an imbalanced set.
    pub draws_per_sample: usize,
    /// Of the poses, this many are the trajectory's own waypoints right at the grasp:
    /// unperturbed, free by construction and rare among the perturbed draws, they keep the
    /// collision field from marking the goals themselves.
    pub approach: usize,
    /// ... each one of the trajectory's last this many waypoints.
    pub approach_waypoints: usize,
}

impl Default for CollisionLabelConfig {
    fn default() -> Self {
        CollisionLabelConfig {
            per_trajectory: 16,
            positive_fraction: 0.5,
            translation_sigma: 0.02,
            rotation_sigma: 0.25,
            margin: 0.1,
            draws_per_sample: 20,
            approach: 1,
            approach_waypoints: 3,
        }
    }
}

impl CollisionLabelConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), OutOfRange> {
        let non_negative = |v: f64| v >= 0.0;
        check::real(
            "collision_labels.positive_fraction",
            self.positive_fraction,
            |v| (0.0..=1.0).contains(&v),
            "0 ..= 1",
        )?;
        check::real(
            "collision_labels.translation_sigma",
            self.translation_sigma,
            non_negative,
            "[0, inf)",
        )?;
        check::real(
            "collision_labels.rotation_sigma",
            self.rotation_sigma,
            non_negative,
            "[0, inf)",
        )?;
        check::real(
            "collision_labels.margin",
            self.margin,
            non_negative,
            "[0, inf)",
        )?;
        check::count(
            "collision_labels.per_trajectory",
            self.per_trajectory,
            0,
            100_000,
        )?;
        check::count(
            "collision_labels.draws_per_sample",
            self.draws_per_sample,
            1,
            100_000,
        )?;
        check::count(
            "collision_labels.approach",
            self.approach,
            0,
            self.per_trajectory,
        )?;
        check::count(
            "collision_labels.approach_waypoints",
            self.approach_waypoints,
            1,
            100_000,
        )
    }
}

/// Where a labelled pose came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Waypoint = 0,
    Grasp = 1,
    Uniform = 2,
    /// One of the trajectory's last waypoints, as it is.
    Approach = 3,
    /// The start of a near-goal trajectory ([`NearGoalConfig::collision_labels`]).
    NearGoal = 4,
}

/// Draws labelled poses (object frame) around `waypoints` (a trajectory, may be empty)
/// and `grasp`.
pub(crate) fn collision_samples(
    object: &Object,
    grid: &nmf_core::SdfGrid,
    checker: &CollisionChecker,
    waypoints: &[Pose],
    grasp: &Pose,
    config: &CollisionLabelConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<(Pose, bool, Source)> {
    let want = config.per_trajectory;
    let want_pos = (want as f64 * config.positive_fraction).round() as usize;
    let (lo, hi) = object.bounds();
    let m = config.margin;
    let mut out = Vec::with_capacity(want);
    let (mut pos, mut neg) = (0, 0);
    let mut keep = |pose: Pose, collides: bool, source: Source, out: &mut Vec<_>| {
        if collides && pos < want_pos {
            pos += 1;
            out.push((pose, true, source));
        } else if !collides && neg < want - want_pos {
            neg += 1;
            out.push((pose, false, source));
        }
    };
    if !waypoints.is_empty() {
        let last = config.approach_waypoints.clamp(1, waypoints.len());
        for _ in 0..config.approach.min(want) {
            let pose = waypoints[waypoints.len() - 1 - rng.random_range(0..last)];
            keep(
                pose,
                checker.collides(object, grid, &pose),
                Source::Approach,
                &mut out,
            );
        }
    }
    for draw in 0..want * config.draws_per_sample {
        if out.len() == want {
            break;
        }
        let (pose, source) = match draw % 3 {
            0 if !waypoints.is_empty() => (
                perturb(
                    &waypoints[rng.random_range(0..waypoints.len())],
                    config,
                    rng,
                ),
                Source::Waypoint,
            ),
            0 | 1 => (perturb(grasp, config, rng), Source::Grasp),
            _ => {
                let tcp = Vector3::new(
                    rng.random_range(lo.x - m..=hi.x + m),
                    rng.random_range(lo.y - m..=hi.y + m),
                    rng.random_range(lo.z - m..=hi.z + m),
                );
                let pose = Pose::from_parts(Translation3::from(tcp), random_rotation(rng))
                    * Gripper::tcp().inverse();
                (pose, Source::Uniform)
            }
        };
        keep(
            pose,
            checker.collides(object, grid, &pose),
            source,
            &mut out,
        );
    }
    out
}

/// Settings of the near-goal samples: short trajectories from poses drawn around the
/// goals to the goal, so that the path-length field has labels all around each grasp
/// and not only along the trajectories that converge on it. Within a few centimetres of
/// a goal those arrive from few directions, and the field, fitted to them alone, stays
/// near zero over a basin wider than a grasp's tolerance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct NearGoalConfig {
    /// Near-goal trajectories: per trajectory slot, this many short trajectories from a pose
    /// drawn around a goal straight to it (densified and checked as any trajectory; the goals
    /// take turns, so each has its share whichever goals the planned trajectories end at).
    /// They give the path-length field labels all around each grasp: the planned
    /// trajectories reach a goal from few directions, and a field fitted to them alone stays
    /// near zero over a basin wider than a grasp's tolerance. 0 keeps the paper's data.
    pub per_trajectory: usize,
    /// Standard deviation of the start's TCP offset from the goal's (m).
    pub translation_sigma: f64,
    /// Standard deviation of its rotation about the TCP (rad).
    pub rotation_sigma: f64,
    /// Draws before one is given up (a start that collides or does not densify is redrawn).
    pub attempts: usize,
    /// Each one's start is also a collision label (free): free poses around every goal, so
    /// the collision field does not mark the grasp's neighbourhood as colliding and wall the
    /// learned optimum off from it. Added to collision_labels.per_trajectory.
    #[serde(default)]
    pub collision_labels: bool,
}

impl Default for NearGoalConfig {
    fn default() -> Self {
        NearGoalConfig {
            per_trajectory: 4,
            translation_sigma: 0.01,
            rotation_sigma: 0.1,
            attempts: 10,
            collision_labels: true,
        }
    }
}

impl NearGoalConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), OutOfRange> {
        check::count("near_goal.per_trajectory", self.per_trajectory, 0, 1000)?;
        check::count("near_goal.attempts", self.attempts, 1, 1000)?;
        check::real(
            "near_goal.translation_sigma",
            self.translation_sigma,
            |v| v > 0.0 && v <= 0.1,
            "(0, 0.1] (m)",
        )?;
        check::real(
            "near_goal.rotation_sigma",
            self.rotation_sigma,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1] (rad)",
        )
    }

    /// No near-goal samples: what datasets made before them read as.
    pub fn off() -> NearGoalConfig {
        NearGoalConfig {
            per_trajectory: 0,
            collision_labels: false,
            ..NearGoalConfig::default()
        }
    }
}

/// `pose` moved by Gaussian noise, turned about its TCP by a Gaussian angle about a
/// uniformly random axis.
fn perturb(pose: &Pose, c: &CollisionLabelConfig, rng: &mut ChaCha8Rng) -> Pose {
    perturb_tcp(pose, c.translation_sigma, c.rotation_sigma, rng)
}

/// `pose` with its TCP moved by Gaussian noise of `sigma_t` per axis and turned by a
/// Gaussian angle of `sigma_r` about a uniformly random axis through the TCP.
pub(crate) fn perturb_tcp(pose: &Pose, sigma_t: f64, sigma_r: f64, rng: &mut ChaCha8Rng) -> Pose {
    let t = Vector3::new(normal(rng), normal(rng), normal(rng)) * sigma_t;
    let axis = nalgebra::Unit::new_normalize(random_rotation(rng) * Vector3::z());
    let turn = UnitQuaternion::from_axis_angle(&axis, normal(rng) * sigma_r);
    let tcp = pose * Gripper::tcp();
    Translation3::from(t) * tcp * turn * Gripper::tcp().inverse()
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

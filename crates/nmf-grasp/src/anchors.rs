//! Anchor grasps: farthest point sampling over the valid grasps under the keypoint
//! distance, and each anchor's 180° flip about the gripper z axis.

use nalgebra::{UnitQuaternion, Vector3};
use nmf_core::{CollisionChecker, Object, Pose, farthest_point_sampling, step_length};
use serde::Serialize;

use crate::GraspSet;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GoalKind {
    Anchor,
    Flipped,
}

/// A goal pose for trajectory generation.
#[derive(Clone, Debug, Serialize)]
pub struct Goal {
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub pose: Pose,
    pub kind: GoalKind,
    /// Which anchor (0 .. K) this goal is or flips.
    pub anchor: usize,
    /// Index of the anchor's grasp in the grasp set.
    pub grasp: usize,
    /// Whether the pose collides with the object or the table (exact checks). Anchors
    /// never do; a flip can, and is reported rather than dropped.
    pub collides: bool,
}

/// Picks `k` anchors among `set`'s grasps (farthest point sampling with the mean
/// keypoint distance, starting from the best-scoring grasp) and returns each followed by
/// its flip: up to 2k goals. `rest` is the object's pose in the world (for the table).
pub fn anchor_grasps(
    set: &GraspSet,
    k: usize,
    object: &Object,
    rest: &Pose,
    checker: &CollisionChecker,
) -> Vec<Goal> {
    let best =
        set.grasps.iter().enumerate().fold(
            0,
            |b, (i, g)| if g.score > set.grasps[b].score { i } else { b },
        );
    let picked =
        farthest_point_sampling(&set.grasps, k, best, |a, b| step_length(&a.pose, &b.pose));
    let flip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    let collides =
        |p: &Pose| checker.collides_exact(object, p) || checker.hits_table_exact(&(rest * p));
    picked
        .iter()
        .enumerate()
        .flat_map(|(anchor, &grasp)| {
            let pose = set.grasps[grasp].pose;
            let flipped = pose * flip;
            [
                Goal {
                    pose,
                    kind: GoalKind::Anchor,
                    anchor,
                    grasp,
                    collides: collides(&pose),
                },
                Goal {
                    pose: flipped,
                    kind: GoalKind::Flipped,
                    anchor,
                    grasp,
                    collides: collides(&flipped),
                },
            ]
        })
        .collect()
}

//! Anchor grasps: farthest point sampling over the valid grasps under the keypoint
//! distance of the symmetric hand (a grasp and its 180° flip are the same grasp), among
//! the grasps whose both goals are free and reachable; each anchor followed by its flip.

use nalgebra::{UnitQuaternion, Vector3};
use std::sync::OnceLock;

use nmf_core::{
    CollisionChecker, Object, Pose, farthest_point_sampling_admitted, first_admitted, step_length,
};
use serde::{Deserialize, Serialize};

use crate::GraspSet;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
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
}

/// The grasp turned half a turn about the gripper's z axis: the same grasp for the
/// parallel-jaw hand, with the fingers swapped.
pub fn flipped(pose: &Pose) -> Pose {
    pose * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
}

/// The keypoint distance between two grasps of the symmetric hand: to `b` or to its flip,
/// whichever is nearer, so a grasp and its twin are never counted as two places.
pub fn grasp_distance(a: &Pose, b: &Pose) -> f64 {
    step_length(a, b).min(step_length(a, &flipped(b)))
}

/// Picks `k` anchors among `set`'s grasps and returns each followed by its flip: up to
/// 2k goals, every one of them free of the object and the table (exact checks; `rest` is
/// the object's pose in the world) and accepted by `reachable` (the gripper pose in the
/// object frame; the caller's arm and placement); the anchor's grasp is also accepted by
/// `holds` (its pose in the object frame and `rest`; asked once per grasp, last, as it may
/// be a physics trial). The first anchor is the best-scoring such grasp; the rest follow
/// by farthest point sampling under [`grasp_distance`], a grasp that fails a check giving
/// way to the next farthest. The grasps next in line are judged a few at a time, one on
/// each of rayon's threads, with the same anchors as judging them one by one. Fewer than
/// `k` anchors come back only when fewer grasps pass.
pub fn anchor_grasps(
    set: &GraspSet,
    k: usize,
    object: &Object,
    rest: &Pose,
    checker: &CollisionChecker,
    reachable: impl Fn(&Pose) -> bool + Sync,
    holds: impl Fn(&Pose, &Pose) -> bool + Sync,
) -> Vec<Goal> {
    let collides =
        |p: &Pose| checker.collides_exact(object, p) || checker.hits_table_exact(&(rest * p));
    // Each grasp is judged once: the search for the first anchor and the sampling after
    // it may both ask about the same grasp.
    let verdicts: Vec<OnceLock<bool>> = (0..set.grasps.len()).map(|_| OnceLock::new()).collect();
    let admit = |i: usize| {
        *verdicts[i].get_or_init(|| {
            let pose = set.grasps[i].pose;
            let twin = flipped(&pose);
            !collides(&pose)
                && !collides(&twin)
                && reachable(&pose)
                && reachable(&twin)
                && holds(&pose, rest)
        })
    };
    let batch = rayon::current_num_threads();
    let mut by_score: Vec<usize> = (0..set.grasps.len()).collect();
    by_score.sort_by(|&a, &b| set.grasps[b].score.total_cmp(&set.grasps[a].score));
    let mut asked = vec![None; set.grasps.len()];
    let Some(best) = first_admitted(&by_score, batch, &admit, &mut asked) else {
        return Vec::new();
    };
    let picked = farthest_point_sampling_admitted(
        &set.grasps,
        k,
        best,
        |a, b| grasp_distance(&a.pose, &b.pose),
        batch,
        admit,
    );
    picked
        .iter()
        .enumerate()
        .flat_map(|(anchor, &grasp)| {
            let pose = set.grasps[grasp].pose;
            [
                Goal {
                    pose,
                    kind: GoalKind::Anchor,
                    anchor,
                    grasp,
                },
                Goal {
                    pose: flipped(&pose),
                    kind: GoalKind::Flipped,
                    anchor,
                    grasp,
                },
            ]
        })
        .collect()
}

//! Grasps for Neural Motion Fields (`nmf`): the goals every trajectory ends at.
//!
//! [`stable_poses`] finds how an object can rest on the table; [`sample_grasps`] finds
//! collision-free antipodal parallel-jaw grasps for the Franka hand on any mesh, with the
//! object in one of those poses; [`anchor_grasps`] picks K of them by farthest point
//! sampling under the keypoint distance and adds each one's 180° flip about the gripper z
//! axis — the 2K goal poses of the paper.
//!
//! All grasp poses are the gripper frame (nmf-core's convention) in the object frame.

mod anchors;
mod antipodal;
mod stable;

pub use anchors::{Goal, GoalKind, anchor_grasps, flipped, grasp_distance};
pub use antipodal::{Grasp, GraspConfig, GraspSet, sample_grasps};
pub use stable::{StablePose, stable_pose, stable_poses};

/// Errors of the grasp crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The object cannot be used (no hull, no grasp fits, …); the message names it.
    #[error("{0}")]
    Object(String),
    /// A parameter is out of range.
    #[error("invalid {name}: {message}")]
    InvalidParameter { name: &'static str, message: String },
    /// A configuration value is out of its range.
    #[error(transparent)]
    Config(#[from] nmf_core::check::OutOfRange),
    /// The object's grid or surface sample cannot be made (nmf-core's error, kept).
    #[error(transparent)]
    Core(#[from] nmf_core::Error),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

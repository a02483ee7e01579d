//! Core geometry of Neural Motion Fields (`nmf`).
//!
//! Everything later pipeline stages share: the SE(3) toolkit with the 6D rotation
//! representation and the 9-number pose vector ([`se3`]), the Franka hand model with its
//! keypoints, exact collision boxes and conservative spheres ([`gripper`]), objects —
//! built-in or loaded from OBJ/STL — with surface sampling ([`object`]), exact and
//! gridded signed distance ([`distance`]), gripper collision checks ([`collision`]),
//! the path length of paper eq. 1 ([`path`]) and farthest point sampling ([`fps`]).
//!
//! Conventions (see ARCHITECTURE.md): metres, radians, seconds; world z up with the table
//! top at z = 0; poses are [`Pose`] (`nalgebra::Isometry3<f64>`); the gripper frame has
//! +z along the approach and the fingers closing along x.

pub mod bridge;
pub mod camera;
pub mod check;
pub mod collision;
pub mod distance;
mod error;
pub mod fps;
#[cfg(feature = "fuzz")]
pub mod fuzz;
pub mod gripper;
pub mod io;
pub mod object;
pub mod path;
pub mod se3;
pub mod seed;
pub mod spheres;

pub use collision::{CollisionChecker, TABLE_HEIGHT};
pub use distance::SdfGrid;
pub use error::{Error, Result, explain};
pub use fps::{farthest_point_sampling, farthest_point_sampling_admitted, first_admitted};
pub use gripper::Gripper;
pub use object::{Object, SurfaceSample};
pub use path::{path_length, remaining_path_lengths, step_length};
pub use se3::Pose;

//! The robot arm of Neural Motion Fields (`nmf`): a serial chain loaded from URDF, with
//! forward kinematics (one configuration, or thousands at once in structure-of-arrays
//! form), the geometric Jacobian, damped-least-squares inverse kinematics, and a sphere
//! model for self and world collision. A Franka Panda with the Franka hand ships with it
//! ([`Robot::panda`]).
//!
//! Conventions: the world frame is the robot base frame moved by [`Robot::base`]; joint
//! values in radians (revolute) or metres (prismatic), in chain order.

mod collision;
mod error;
mod ik;
mod kinematics;
mod model;
mod sincos;

pub use collision::{SphereModel, Sweep, WorldSpheres};
pub use error::{Error, Result};
pub use ik::{IkOptions, IkResult};
pub use kinematics::TcpBatch;
pub use model::{
    Joint, JointKind, Link, MAX_SPHERES_PER_GEOMETRY, MeshPaths, PANDA_ACCELERATION_LIMITS,
    PANDA_HOME, PANDA_URDF, Robot,
};

//! The controller of Neural Motion Fields (`nmf`): MPPI in joint space, STORM-style, on
//! the learned grasp cost.
//!
//! Each control step samples `particles` joint-acceleration sequences over a horizon
//! (fixed Halton noise on B-spline knots around a warm-started mean), rolls each out
//! with a double integrator, and scores it: stop and joint-limit costs at every step;
//! self-collision, arm–table and arm–object collision and manipulability at every
//! `collision_every`-th step; the task cost — the learned grasp cost of the gripper pose
//! in the object frame ([`GraspCost`]) or pose reaching for the oracle
//! ([`PoseReaching`]) — at every `task_every`-th step, all particles' poses in one
//! batched call. Samples with a NaN or infinite cost are discarded and counted. The
//! mean moves to the exp(−cost/λ)-weighted average and its first acceleration is
//! applied.

mod config;
mod cost;
mod mppi;
mod noise;

pub use config::{CostConfig, MppiConfig, valid_covariance};
pub use cost::{GraspCost, ObjectGeometry, PoseReaching, TaskCost, World};
pub use mppi::{Mppi, State, StepReport};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Config(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

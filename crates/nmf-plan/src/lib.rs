//! Planning for Neural Motion Fields (`nmf`): the trajectories the fields learn from.
//!
//! A [`Scene`] holds the object at its place on the table in front of the robot, the
//! gripper and the workspace bounds, and answers validity queries (the fast conservative
//! sphere check, settled by the exact check when it reports a possible collision, so a
//! pose is valid exactly when the open gripper is clear of object and table). [`plan`]
//! runs RRT or RRT-Connect in SE(3) under the keypoint metric, with optional
//! shortcutting; [`sample_start`] draws a start near a goal; [`densify`] turns a planned
//! path into a robot trajectory (IK at every waypoint, joint-space interpolation, FK) and
//! labels every dense waypoint with its remaining path length.

mod densify;
mod rrt;
mod scene;

pub use densify::{DensifyConfig, DensifyFailure, Trajectory, densify, goal_configuration};
pub use rrt::{PlanFailure, PlannedPath, PlannerConfig, PlannerKind, plan};
pub use scene::{Scene, StartConfig, sample_start};

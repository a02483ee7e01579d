//! Evaluation of Neural Motion Fields (`nmf`): reaching episodes with a static or moving
//! object ([`Bench::run_episode`]), the pose errors to the closest grasp at every step,
//! collisions and joint-limit violations, and their summary over a run ([`Summary`]);
//! grasp trials ([`Bench::grasp_trial`]): a grasp pose from the learned cost or the
//! ground truth, reached by MPC from home, and the reach, the closing, the lift and the
//! hold played in physics ([`PhysicsObject::trial`]), also at perturbations of the pose.

mod grasp;
mod physics;
mod reach;
mod summary;

pub use grasp::{
    BASIN_START_ROTATION_DEG, BASIN_START_TRANSLATION, GoalBasin, GraspAttempt, GraspSource,
    GraspSummary, GraspTrial, GraspTrialConfig, Perturbation, goal_basins, summarise_grasps,
};
pub use physics::{
    Approach, ArmSphere, Contact, Outcome, Part, PhysicsConfig, PhysicsObject, TrialResult,
};
pub use reach::{
    Bench, ClosestGrasp, Command, Controller, EpisodeResult, EpisodeSpec, GraspError, Mode,
    ReachConfig, StepRecord,
};
pub use summary::{Curve, Stats, Summary, Timing, summarise, timing, wilson_interval};

use nmf_core::{CollisionChecker, Gripper, Object, SdfGrid};
use nmf_robot::{IkOptions, Robot};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Episode(String),
    #[error("{0}")]
    Setup(String),
    /// The object's stable poses or grasps cannot be found (nmf-grasp's error, kept).
    #[error("{object}: {source}")]
    Grasp {
        object: String,
        #[source]
        source: nmf_grasp::Error,
    },
    /// The object's signed-distance grid cannot be made (nmf-core's error, kept).
    #[error("{object}: {source}")]
    Grid {
        object: String,
        #[source]
        source: nmf_core::Error,
    },
    /// A configuration value is out of its range.
    #[error(transparent)]
    Range(#[from] nmf_core::check::OutOfRange),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Bench {
    /// The bench for `object` in its most likely stable pose with the built-in Panda,
    /// the open Franka hand and the default grasp sampler and IK.
    pub fn panda(object: Object) -> Result<Bench> {
        let robot = Robot::panda();
        let gripper_link = robot.link_index("nmf_gripper");
        Bench::new(
            object,
            0,
            Gripper::default(),
            &nmf_grasp::GraspConfig::default(),
            robot,
            nmf_robot::PANDA_ACCELERATION_LIMITS.to_vec(),
            gripper_link,
            IkOptions::default(),
        )
    }

    /// The bench for `object` resting in its stable pose `stable_pose` (most likely
    /// first): its grid, its grasp set (sampled as for the dataset), the robot.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        object: Object,
        stable_pose: usize,
        gripper: Gripper,
        grasps: &nmf_grasp::GraspConfig,
        robot: Robot,
        acceleration_limits: Vec<f64>,
        gripper_link: Option<usize>,
        ik: IkOptions,
    ) -> Result<Bench> {
        ik.validate()?;
        let setup = |e: &dyn std::fmt::Display| Error::Setup(format!("{}: {e}", object.name()));
        let grasp = |source| Error::Grasp {
            object: object.name().to_string(),
            source,
        };
        let poses = nmf_grasp::stable_poses(&object).map_err(grasp)?;
        let rest = poses
            .get(stable_pose)
            .ok_or_else(|| {
                setup(&format!(
                    "stable pose {stable_pose} does not exist (it has {})",
                    poses.len()
                ))
            })?
            .pose;
        let set = nmf_grasp::sample_grasps(&object, &rest, &gripper, grasps).map_err(grasp)?;
        if set.grasps.is_empty() {
            return Err(setup(&"no grasp found; nothing to reach"));
        }
        if acceleration_limits.len() != robot.dof() {
            return Err(Error::Config(format!(
                "{} acceleration limits for a robot of {} joints",
                acceleration_limits.len(),
                robot.dof()
            )));
        }
        let grid = SdfGrid::with_spec(&object, &grasps.sdf).map_err(|source| Error::Grid {
            object: object.name().to_string(),
            source,
        })?;
        let path_scene = nmf_plan::Scene::with_grid(
            object.clone(),
            grid.clone(),
            rest,
            gripper.clone(),
            reach::PATH_BOUNDS,
        );
        Ok(Bench {
            path_scene,
            robot,
            acceleration_limits,
            grid,
            checker: CollisionChecker::new(gripper),
            rest,
            grasps: set.grasps.iter().map(|g| g.pose).collect(),
            grasp_scores: set.grasps.iter().map(|g| g.score).collect(),
            grasp_config: grasps.clone(),
            gripper_link,
            ik,
            holds: Default::default(),
            object,
        })
    }
}

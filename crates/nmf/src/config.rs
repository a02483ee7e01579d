//! The one configuration file of nmf. Every field has a default that matches the paper
//! (or, where the paper is silent, a measured choice, said so in its comment); unknown
//! keys and out-of-range values are errors that name the key.

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// The full default configuration with every field documented; `nmf config` prints it.
/// A test keeps it equal to `Config::default()`.
pub const DEFAULT_TOML: &str = r#"# nmf configuration. Units: metres, radians, seconds.
# Every field may be left out; the value shown is its default.

# Seed of every random process, unless a command's --seed overrides it. The same seed
# and configuration give the same output bytes.
seed = 0

[gripper]
# Opening (m) between the finger pads of the open Franka hand used for collision
# checks: 0 ..= 0.08 (the hand's full stroke, as in the paper's grasp data).
opening = 0.08

[object]
# Points of `nmf objects sample` (the encoders' input size is model.points).
cloud_points = 1024

[sdf]
# Spacing (m) of the precomputed signed-distance grid used by the fast collision
# check. The fast check pads every sphere by the grid's error bound (√3/2 · spacing =
# 3.5 mm at 4 mm), so a finer grid is less pessimistic and slower to build.
resolution = 0.004
# Margin (m) by which the grid extends past the object's bounding box on every side.
padding = 0.05

[grasps]
# Coulomb friction coefficient μ at the finger pads; the friction cone's half angle is
# atan μ.
friction = 0.5
# Surface points sampled as first contacts.
samples = 2000
# Approach directions tried about each grasp axis (evenly spaced, random offset).
approaches = 8
# How far the gripper is pushed onto the object past the centred grasp (m; positive
# brings the contacts nearer the palm). Each must keep the contacts on the finger pads,
# which run from 19 mm before the TCP to 9 mm past it.
depths = [-0.005, 0.0, 0.005, 0.01, 0.015]
# Narrowest accepted grasp (m).
min_width = 0.001
# Anchor grasps K, picked by farthest point sampling; the goal set has 2K poses, each
# anchor and its 180° flip about the gripper z axis (paper: 16).
anchors = 16
# Anchors only among the grasps that hold in the [physics] trial with the hand straight
# in from trial.pregrasp (the test of `nmf grasps --physics` and of the oracle's grasps):
# an antipodal grasp may still drop or slip the object when lifted, and the learned
# cost leads the hand to the anchors. false: any antipodal grasp (the paper's).
anchors_hold = true
# Stable pose the object rests in while grasps are checked against the table
# (0: the most likely; `nmf grasps` lists them).
stable_pose = 0

[dataset]
# Trajectory slots of `nmf generate` (--trajectories overrides); each slot yields one
# trajectory unless all its attempts fail (counted in the manifest).
trajectories = 10000
# Attempts per slot: a random goal, a start near it, a plan, densification.
retries = 10
# Slots per Parquet file; also the unit of --resume and of sharding.
chunk = 10000
# Where on the table (world x, y; the robot base is at the origin) the object stands, in
# its stable pose grasps.stable_pose.
place = [0.5, 0.0]
# Bounds of the gripper's TCP while planning (world frame): [min, max] corners.
bounds = [[0.2, -0.35, 0.0], [0.8, 0.35, 0.6]]

[planner]
# "rrt-connect" (default: bidirectional, with shortcutting) or "rrt" (the paper's,
# with goal bias; set shortcut_attempts = 0 for the paper's unshortened paths).
planner = "rrt-connect"
# Longest tree edge as a fraction of the space's extent (OMPL: 0.2). Distances are the
# mean keypoint distance.
range = 0.2
# Probability of sampling the goal, RRT only (OMPL: 0.05).
goal_bias = 0.05
# Motion-check spacing as a fraction of the extent (OMPL: 0.01).
resolution = 0.01
# Samples before a query fails.
max_iterations = 5000
# Random shortcut attempts on each path (0: no shortcutting).
shortcut_attempts = 50

[start]
# Range of the start TCP's distance from the goal's TCP (m).
translation = [0.05, 0.3]
# Largest rotation of the start about the TCP away from the goal's orientation (rad).
rotation = 1.5707963267948966
# Draws of a valid start before the attempt gives up.
attempts = 100
# Goals nearest the start (mean keypoint distance) that each attempt plans to; the
# shortest plan that densifies is kept, so every label is a path length to the
# nearest goal. 1 is the paper's: one plan, to the goal the start was drawn around,
# which labels nearby poses with lengths to different goals (see BENCHMARKS.md).
goals = 4

[densify]
# Largest keypoint distance between IK waypoints along the planned path (m).
waypoint_spacing = 0.05
# Largest joint change between dense waypoints (rad).
max_joint_step = 0.05
# Largest joint change between consecutive IK solutions before it counts as a jump to
# another IK branch, and the attempt is rejected (rad).
max_ik_jump = 0.5
# Trajectories whose start has a longer remaining path are dropped (paper: phi = 1.0 m).
phi = 1.0
# The motion between dense waypoints is checked too, at joint-space steps small enough
# that no point of the gripper and no arm sphere's centre moves more than this (m): a
# collision between two checks reaches at most half of it into the object.
motion_resolution = 0.002

[collision_labels]
# Poses labelled with the exact gripper-object collision check per trajectory slot.
per_trajectory = 16
# Share of colliding poses among them (class balance).
positive_fraction = 0.5
# Standard deviation of the translation perturbation of waypoints and grasps (m).
translation_sigma = 0.02
# Standard deviation of their rotation perturbation about the TCP (rad).
rotation_sigma = 0.25
# Uniform poses: TCPs in the object's bounding box grown by this much (m).
margin = 0.1
# Draws per wanted pose before a slot settles for an imbalanced set.
draws_per_sample = 20
# Of the poses, this many are the trajectory's own waypoints right at the grasp:
# unperturbed, free by construction and rare among the perturbed draws, they keep the
# collision field from marking the goals themselves.
approach = 1
# ... each one of the trajectory's last this many waypoints.
approach_waypoints = 3

[roadmap]
# Roadmap labels: once all trajectories are made, every waypoint is joined to its
# nearest waypoints (keypoint metric) by edges the open gripper can follow straight
# (checked against object, table and bounds), and its label becomes its shortest path
# length to a grasp through all trajectories; each trajectory's own length stays in
# the files as trajectory_length. A planner's detours otherwise give nearby poses very
# different labels (see BENCHMARKS.md). 0 neighbours keeps the paper's labels.
neighbours = 8
# Longest edge (keypoint metric, m): about densify.waypoint_spacing.
radius = 0.05
# Spacing (m) of the collision checks along an edge.
check_spacing = 0.01
# Every stride-th waypoint of each trajectory (and its last) is joined to its
# neighbours; 1 joins all. Larger is faster (the k-NN is the roadmap's main cost; see
# BENCHMARKS.md for what 4 gives).
stride = 1

[near_goal]
# Near-goal trajectories: per trajectory slot, this many short trajectories from a pose
# drawn around a goal straight to it (densified and checked as any trajectory; the goals
# take turns, so each has its share whichever goals the planned trajectories end at).
# They give the path-length field labels all around each grasp: the planned
# trajectories reach a goal from few directions, and a field fitted to them alone stays
# near zero over a basin wider than a grasp's tolerance. 0 keeps the paper's data.
per_trajectory = 4
# Standard deviation of the start's TCP offset from the goal's (m).
translation_sigma = 0.01
# Standard deviation of its rotation about the TCP (rad).
rotation_sigma = 0.1
# Draws before one is given up (a start that collides or does not densify is redrawn).
attempts = 10
# Each one's start is also a collision label (free): free poses around every goal, so
# the collision field does not mark the grasp's neighbourhood as colliding and wall the
# learned optimum off from it. Added to collision_labels.per_trajectory.
collision_labels = true

[robot]
# URDF of the arm (a serial chain of revolute, continuous, prismatic and fixed joints);
# empty for the built-in Franka Panda with the Franka hand.
urdf = ""
# Tip link, whose frame is the TCP; empty for the chain's only leaf (built-in: nmf_tcp).
tip = ""
# Link that carries the open gripper's collision spheres; empty for nmf_gripper when the
# chain has that link (the built-in Panda does), else none.
gripper_link = ""
# Where the Franka hand sits on another arm: the gripper frame in the tip link's frame,
# x, y, z, qw, qx, qy, qz (a flange adapter); the hand's links nmf_gripper (with its
# spheres) and nmf_tcp (the TCP) are added there. Empty: no hand is mounted.
gripper_mount = []
# Pose of the robot base in the world frame: x, y, z, qw, qx, qy, qz. The table top is
# the plane z = 0 of the world.
base = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
# Joint acceleration limits (rad/s² or m/s²), one per joint; Franka's datasheet ddq_max.
acceleration_limits = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
# Joint jerk limits (rad/s³ or m/s³), one per joint; Franka's datasheet dddq_max.
jerk_limits = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]

[ik]
# Largest accepted TCP position error (m).
position_tolerance = 0.001
# Largest accepted TCP rotation error (degrees).
rotation_tolerance_deg = 0.5
# Damped-least-squares iterations per attempt.
max_iterations = 150
# Damping λ of the least-squares step (J Jᵀ + λ² I)⁻¹.
damping = 0.02
# Largest joint change per iteration (rad or m).
max_step = 0.3
# Attempts from random configurations after the seeded attempt fails.
restarts = 20

[model]
# Points per object cloud the encoders take (paper: 1,024).
points = 1024
# Neighbours per point in each EdgeConv graph (DGCNN: 20).
k = 20
# Output channels of the EdgeConv blocks; each block rebuilds the k-NN graph in its
# input's feature space (DGCNN's dynamic graph).
edge_channels = [64, 64, 128, 256]
# Size of the global point-cloud feature (paper: d = 512).
feature = 512
# Fully connected layers of each field's head, output layer included (paper: 20 of
# width 256; 8 of 128 run 12x faster on a CPU, which the 50 Hz controller needs).
layers = 8
# Width of the heads' hidden layers (paper: 256).
hidden = 128
# Negative slope of the encoders' LeakyReLU (DGCNN: 0.2).
leaky_slope = 0.2
# V-hat from the path-length head's output z: "linear" (V = s z: keeps a slope right
# down to each goal, where a ReLU head can make a sharp minimum), or "softplus"
# (positive, but flat over a basin around each goal: V -> 0 needs z -> -inf).
path_output = "linear"

[train]
# Epochs of `nmf train` (--epochs overrides); a checkpoint is written after each.
epochs = 10
# Adam with PyTorch's semantics: the learning rate (paper: 2e-3) ...
learning_rate = 0.002
# ... weight decay added to the gradient as an L2 term (paper: 1e-6) ...
weight_decay = 1e-6
# ... the decay rate of the gradient's running mean ...
beta1 = 0.9
# ... and of its running square ...
beta2 = 0.999
# ... and PyTorch's epsilon 1e-8 (burn's default is 1e-5).
epsilon = 1e-8
# Point clouds per step, each a fresh surface sample of a dataset's object. The paper's
# batch of 32 counts clouds; on a CPU the encoders dominate a step (a cloud costs as
# much as ~1,000 poses), so the default encodes 1 cloud and pairs it with
# poses_per_cloud poses. With several datasets, raise it so steps mix objects.
clouds_per_step = 1
# Poses per cloud and step, for each field.
poses_per_cloud = 1024
# Share of trajectories (path-length field) and of collision samples held out for
# validation.
validation_fraction = 0.05
# Share of the other trajectories (and collision samples) trained on, drawn by
# trajectory with the seed; the validation set does not depend on it (the paper's
# training-set fraction ablation: `nmf experiment fraction`).
data_fraction = 1.0
# Validation poses evaluated per field after each epoch (evenly strided subset).
validation_max = 20000
# Training poses per epoch and field (0: one pass over the path-length training set).
# The default, 200 steps, checkpoints every few minutes on a CPU.
samples_per_epoch = 204800
# The path-length loss weighs a pose with label y (m) by
# 1 + near_goal_weight * exp(-y / near_goal_scale): the grasp search needs the field
# sharp in the last centimetres before a grasp. 0 is a plain L1.
near_goal_weight = 0.0
# The label (m) over which that extra weight falls by a factor e.
near_goal_scale = 0.02

[mpc]
# MPPI in joint space over joint accelerations (STORM's Franka reacher where it has a
# number). Sampled acceleration sequences per control step (STORM: 500; fewer here,
# since each costs 10 poses through both fields, and a step has 20 ms: BENCHMARKS.md).
particles = 256
# Steps of the horizon (STORM: 30).
horizon = 30
# Step length (s) of the first half of the horizon; also the control and simulation
# period (50 Hz).
dt = 0.02
# Step length (s) the second half of the horizon ramps up to (a 2.04 s look-ahead).
dt_last = 0.2
# B-spline knots per joint of the Halton noise over the horizon.
knots = 5
# Discount of the cost along the horizon.
gamma = 0.98
# Temperature of the exponential sample weights.
temperature = 1.0
# Step size of the mean update.
step_size = 0.98
# Variance of the acceleration noise per joint ((rad/s²)²).
covariance = 0.005
# Share of the samples that apply zero acceleration.
zero_fraction = 0.02
# Updates of the mean per control step.
iterations = 1

[cost]
# Weight of the task cost: the learned grasp cost V + w_c [p >= tau] (metres of path
# length), or the oracle's pose reaching (metres).
task = 100.0
# The task cost is evaluated at every task_every-th horizon step and the last: one pose
# through both fields costs ~57 us on 2 cores, so particles x horizon / task_every
# poses set the model's share of a step. Sparser than 3 steps reaches poorly (the plan
# defers the approach to the unevaluated long steps).
task_every = 3
# Weight w_c of the collision indicator inside the grasp cost, and its threshold tau.
grasp_collision = 1.0
# Threshold tau on the predicted collision probability.
grasp_threshold = 0.25
# In the controller, the hand also counts as in collision where the exact
# gripper-object check on the object's mesh says so (the evaluations know the mesh;
# the static trials' grasp search does not use it); false: the learned collision
# field alone, as in the paper.
grasp_geometry = true
# Weight of the stop cost: joint speed a stop_deceleration share of the acceleration
# limit could not bring to rest before the horizon ends (squared excess). Heavier
# stop costs let the arm drift off a goal it reached (BENCHMARKS.md: 1 holds best).
stop = 1.0
# Share of the acceleration limit the stop cost assumes for braking.
stop_deceleration = 0.5
# Weight of the joint-limit cost (linear excess past the margins).
joint_limits = 1000.0
# Margin (rad) inside the position limits where the joint-limit cost starts.
limit_margin = 0.1
# Share of the velocity limit above which the joint-limit cost starts.
velocity_fraction = 0.9
# Cost of a sample state in self-collision (sphere model).
self_collision = 1000.0
# Cost of a sample state whose arm spheres touch the table or the object (the gripper's
# contact with the object is the learned collision field's).
world_collision = 1000.0
# Collision and manipulability terms are checked at every collision_every-th horizon
# step and the last.
collision_every = 5
# Weight of the manipulability cost, (t - m) / t below t = manipulability_threshold of
# m = sqrt(det(J J^T)).
manipulability = 10.0
# Manipulability threshold t (STORM: 0.1 for its normalisation).
manipulability_threshold = 0.05
# Oracle pose reaching: weight of the rotation part (keypoint distance about the TCP)
# beside the TCP translation.
reach_rotation = 3.0
# Carry the object along the horizon at the velocity observed between the last two
# control steps, so a moving object is reached where it will be (false: where it is
# now, as in the paper).
predict_motion = true

[reach]
# Simulation (= control) steps per episode of `nmf eval reach` (paper: 1,000).
steps = 1000
# World x range (m) of the object's place; its yaw is uniform.
place_x = [0.4, 0.6]
# World y range (m) of the object's place. A moving object stays in this area.
place_y = [-0.2, 0.2]
# Speed range (m/s) of a moving object, in a random direction in the table plane.
speed = [0.005, 0.015]
# Distance range (m) of the start TCP from a random grasp's TCP.
start_translation = [0.15, 0.3]
# Largest rotation (rad) of the start away from that grasp's orientation.
start_rotation = 0.7853981633974483
# A grasp is reached when the last step is within this TCP distance (m) ...
reach_translation = 0.02
# ... and this rotation (degrees) of the closest grasp, with no collision.
reach_rotation_deg = 15.0

[trial]
# `nmf eval grasp`: the learned grasp pose by cross-entropy search over SE(3) on the
# grasp cost: poses per iteration, ...
samples = 500
# ... iterations, ...
iterations = 8
# ... and the elite count each next distribution is fitted to.
elites = 25
# The first iteration draws TCP positions within this distance (m) of the object's
# centre, orientations uniformly. (The object's place is drawn from [reach].)
search_radius = 0.2
# The arm reaches a pre-grasp this far (m) back along the approach first, then the grasp.
pregrasp = 0.08
# The MPC's noise variance ((rad/s^2)^2) from the pre-grasp on, in place of
# mpc.covariance: the broad noise that crosses the workspace fast jitters the hand on
# the last centimetres, where a finger that strays knocks the object.
approach_covariance = 0.0025
# Simulated time (s) the pose-reaching MPC gets to bring the hand from home to the grasp.
reach_seconds = 30.0
# The hand is there when its TCP is within this distance (m) ...
settle_translation = 0.003
# ... and rotation (degrees) of the grasp; the physics trial closes the fingers there.
settle_rotation_deg = 3.0
# Robustness: the physics trial also runs this many times with the whole reach moved
# rigidly, so the grasp pose shifts by ...
perturbations = 6
# ... this distance (m, a random direction) ...
perturb_translation = 0.003
# ... and turns this much (degrees, a random axis through the TCP); trials.json says how
# many of them hold.
perturb_rotation_deg = 3.0
# The search's result is then refined by gradient descent on the learned path length
# (steps that would raise the cost, the collision term included, are not taken): at
# most this many steps ...
refine_steps = 100
# ... the first this long (m of hand motion; longer after a step that helps, halved
# after one that does not). 0 steps: the search's result as it is.
refine_step = 0.002
# `nmf eval grasp --mode dynamic`: the object rides a conveyor belt (at a speed in
# reach.speed, in a direction that keeps it in the placement area this long); the arm
# gets this many seconds before the fingers close regardless ...
moving_seconds = 20.0
# ... and closes them once the cost of the hand's pose (the learned V̂ + w_c·[p̂ ≥ τ];
# the oracle: the mean keypoint distance to its grasp; both a path length, m) is at most
# this ...
close_cost = 0.005
# ... and the TCP moves at most this fast (m/s) relative to the object.
close_speed = 0.01

[physics]
# The physics grasp trial (rapier3d; also `nmf grasps --physics`): the object resting on
# the table, the open hand (and the arm's spheres near the object) following the reach in
# physics, then closing, lifting and holding. Time step (s): 1/240, PyBullet's and Isaac
# Gym's examples'.
dt = 0.004166666666666667
# Coulomb friction coefficient of every contact (finger pads, object, table): the
# coefficient the grasp sampler's friction cones assume (grasps.friction).
friction = 0.5
# Object density (kg/m³): water, a filled carton or bottle; the load case, in which a grasp
# far from the centre of mass must resist a torque (box_a weighs 0.3 kg, box_b 0.47 kg).
density = 1000.0
# Most force (N) each finger pushes with when closing: a grasp that does not crush a box
# (the Franka hand holds up to 70 N continuously; franka_gripper's Grasp action: 0-70 N).
grip_force = 20.0
# Closing speed of each finger (m/s; the Franka hand's maximum is 0.1).
finger_speed = 0.05
# Time (s) the fingers get to close.
close_seconds = 1.0
# The hand then lifts this far (m) ...
lift = 0.15
# ... over this time (s) ...
lift_seconds = 1.5
# ... and holds for this time (s).
hold_seconds = 2.0
# The hand comes in from the pre-grasp (trial.pregrasp back along its approach axis) at
# this speed (m/s): the set-point of a grasp trial's reach moves along that line at it
# (while the hand keeps within 1 cm and 10 deg of it), and `nmf grasps --physics` moves
# the hand straight in at it.
approach_speed = 0.05
# Held: the object's lowest point rose at least half the lift, both fingers still touch it,
# and between closing and the end of the hold it moved less than this (m, its centre of
# mass) ...
tolerance_translation = 0.01
# ... and turned less than this (degrees) in the hand's frame. The same bounds before the
# fingers close: beyond them the object was knocked.
tolerance_rotation_deg = 10.0

[experiment]
# `nmf experiment`: the paper's ablations on one object. Each variant is this
# configuration with one field changed; it gets a dataset of this many trajectories, ...
trajectories = 20000
# ... a training of this many epochs (train.samples_per_epoch poses each), ...
epochs = 2
# ... and this many learned reaching episodes per setting (static, moving), beside the
# oracle's, ...
episodes = 6
# ... of this many steps (sized so the three experiments run in about two hours on a
# 2-core machine; the paper's are 1,000 steps).
steps = 400
# train.data_fraction of each variant of `nmf experiment fraction` (paper: 5, 10, 100 %).
fractions = [0.05, 0.1, 1.0]
# grasps.anchors of each variant of `nmf experiment anchors` (paper: 2, 16, 32).
anchors = [2, 16, 32]
# Planners of `nmf experiment planner`, as `nmf generate --planner`: "rrt" is plain RRT
# with goal bias and no shortcutting (the paper's), "rrt-connect" is RRT-Connect with
# planner.shortcut_attempts shortcuts.
planners = ["rrt", "rrt-connect"]
"#;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub seed: u64,
    pub gripper: GripperConfig,
    pub object: ObjectConfig,
    pub sdf: nmf_core::distance::GridSpec,
    pub grasps: GraspsConfig,
    pub dataset: DatasetConfig,
    pub planner: nmf_plan::PlannerConfig,
    pub start: nmf_plan::StartConfig,
    pub densify: nmf_plan::DensifyConfig,
    pub collision_labels: nmf_data::CollisionLabelConfig,
    pub roadmap: nmf_data::RoadmapConfig,
    pub near_goal: nmf_data::NearGoalConfig,
    pub robot: RobotConfig,
    pub ik: IkConfig,
    pub model: nmf_model::ModelConfig,
    pub train: nmf_model::TrainConfig,
    pub mpc: nmf_mpc::MppiConfig,
    pub cost: nmf_mpc::CostConfig,
    pub reach: nmf_sim::ReachConfig,
    pub trial: nmf_sim::GraspTrialConfig,
    pub physics: nmf_sim::PhysicsConfig,
    pub experiment: ExperimentConfig,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    pub trajectories: u64,
    pub epochs: usize,
    pub episodes: usize,
    pub steps: usize,
    pub fractions: Vec<f64>,
    pub anchors: Vec<usize>,
    pub planners: Vec<nmf_plan::PlannerKind>,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            trajectories: 20_000,
            epochs: 2,
            episodes: 6,
            steps: 400,
            fractions: vec![0.05, 0.1, 1.0],
            anchors: vec![2, 16, 32],
            planners: vec![
                nmf_plan::PlannerKind::Rrt,
                nmf_plan::PlannerKind::RrtConnect,
            ],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    pub trajectories: u64,
    pub retries: usize,
    pub chunk: u64,
    pub place: [f64; 2],
    pub bounds: [[f64; 3]; 2],
}

impl Default for DatasetConfig {
    fn default() -> Self {
        let scene = nmf_data::SceneConfig::default();
        DatasetConfig {
            trajectories: 10_000,
            retries: 10,
            chunk: 10_000,
            place: scene.place,
            bounds: scene.bounds,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspsConfig {
    pub friction: f64,
    pub samples: usize,
    pub approaches: usize,
    pub depths: Vec<f64>,
    pub min_width: f64,
    pub anchors: usize,
    pub anchors_hold: bool,
    pub stable_pose: usize,
}

impl Default for GraspsConfig {
    fn default() -> Self {
        let g = nmf_grasp::GraspConfig::default();
        GraspsConfig {
            friction: g.friction,
            samples: g.samples,
            approaches: g.approaches,
            depths: g.depths,
            min_width: g.min_width,
            anchors: 16,
            anchors_hold: true,
            stable_pose: 0,
        }
    }
}

impl GraspsConfig {
    /// The sampler's settings, with the grid spacing of `[sdf]` and `seed`.
    pub fn sampler(&self, sdf: nmf_core::distance::GridSpec, seed: u64) -> nmf_grasp::GraspConfig {
        nmf_grasp::GraspConfig {
            friction: self.friction,
            samples: self.samples,
            approaches: self.approaches,
            depths: self.depths.clone(),
            min_width: self.min_width,
            sdf,
            seed,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    pub urdf: String,
    pub tip: String,
    pub gripper_link: String,
    pub gripper_mount: Vec<f64>,
    pub base: [f64; 7],
    pub acceleration_limits: Vec<f64>,
    pub jerk_limits: Vec<f64>,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            tip: String::new(),
            gripper_link: String::new(),
            gripper_mount: Vec::new(),
            base: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            acceleration_limits: nmf_robot::PANDA_ACCELERATION_LIMITS.to_vec(),
            jerk_limits: vec![7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    pub position_tolerance: f64,
    pub rotation_tolerance_deg: f64,
    pub max_iterations: usize,
    pub damping: f64,
    pub max_step: f64,
    pub restarts: usize,
}

impl Default for IkConfig {
    fn default() -> Self {
        let o = nmf_robot::IkOptions::default();
        IkConfig {
            position_tolerance: o.position_tolerance,
            rotation_tolerance_deg: o.rotation_tolerance.to_degrees(),
            max_iterations: o.max_iterations,
            damping: o.damping,
            max_step: o.max_step,
            restarts: o.restarts,
        }
    }
}

impl IkConfig {
    /// The solver options, with `seed` for its random restarts.
    pub fn options(&self, seed: u64) -> nmf_robot::IkOptions {
        nmf_robot::IkOptions {
            position_tolerance: self.position_tolerance,
            rotation_tolerance: self.rotation_tolerance_deg.to_radians(),
            max_iterations: self.max_iterations,
            damping: self.damping,
            max_step: self.max_step,
            restarts: self.restarts,
            seed,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    pub opening: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectConfig {
    pub cloud_points: usize,
}

impl Default for GripperConfig {
    fn default() -> Self {
        GripperConfig {
            opening: nmf_core::gripper::MAX_OPENING,
        }
    }
}

impl Default for ObjectConfig {
    fn default() -> Self {
        ObjectConfig { cloud_points: 1024 }
    }
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Config::parse(&text).with_context(|| format!("invalid config {}", path.display()))
    }

    /// Parses and validates configuration text.
    pub fn parse(text: &str) -> Result<Config> {
        let config: Config = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        // serde fills a fixed-size array from the first elements of a longer one; every
        // array given must have the length of the value it sets.
        let given: toml::Table = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        let parsed = toml::Table::try_from(&config)?;
        same_lengths(&given, &parsed, "")?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value's range; the error names the key.
    pub fn validate(&self) -> Result<()> {
        let max = nmf_core::gripper::MAX_OPENING;
        check(
            "gripper.opening",
            self.gripper.opening,
            |v| (0.0..=max).contains(&v),
            &format!("0 ..= {max}"),
        )?;
        if !(1..=1_000_000).contains(&self.object.cloud_points) {
            bail!(
                "object.cloud_points = {} is out of range 1 ..= 1000000",
                self.object.cloud_points
            );
        }
        check(
            "sdf.resolution",
            self.sdf.resolution,
            |v| v > 1e-4 && v <= 0.1,
            "(0.0001, 0.1]",
        )?;
        check(
            "sdf.padding",
            self.sdf.padding,
            |v| (0.0..=1.0).contains(&v),
            "0 ..= 1",
        )?;
        let g = &self.grasps;
        g.sampler(nmf_core::distance::GridSpec::default(), 0)
            .validate()?;
        check_count("grasps.anchors", g.anchors as u64, 1, 100_000)?;
        if let Some(d) = g.depths.iter().find(|d| !(-0.0088..=0.019).contains(*d)) {
            bail!(
                "grasps.depths holds {d}, which moves the contacts off the finger pads (-0.0088 ..= 0.019 m)"
            );
        }
        self.model.validate()?;
        self.train.validate()?;
        self.mpc.validate()?;
        self.cost.validate()?;
        self.reach.validate()?;
        self.trial.validate()?;
        self.physics.validate()?;
        let e = &self.experiment;
        if e.trajectories == 0 || e.epochs == 0 || e.episodes == 0 || e.steps == 0 {
            bail!(
                "experiment.trajectories, experiment.epochs, experiment.episodes and experiment.steps must be at least 1"
            );
        }
        if let Some(f) = e.fractions.iter().find(|f| !(**f > 0.0 && **f <= 1.0)) {
            bail!("experiment.fractions holds {f}; each must be in (0, 1]");
        }
        if let Some(a) = e.anchors.iter().find(|a| !(1..=100_000).contains(*a)) {
            bail!("experiment.anchors holds {a}; each must be in 1 ..= 100000");
        }
        for (key, empty) in [
            ("fractions", e.fractions.is_empty()),
            ("anchors", e.anchors.is_empty()),
            ("planners", e.planners.is_empty()),
        ] {
            if empty {
                bail!("experiment.{key} is empty; give at least one variant");
            }
        }
        let d = &self.dataset;
        nmf_data::SceneConfig {
            stable_pose: self.grasps.stable_pose,
            place: d.place,
            bounds: d.bounds,
            anchors: self.grasps.anchors,
        }
        .validate()?;
        check_count("dataset.trajectories", d.trajectories, 1, 1_000_000_000)?;
        check_count("dataset.retries", d.retries as u64, 1, 1_000_000)?;
        check_count("dataset.chunk", d.chunk, 1, 10_000_000)?;
        self.planner.validate()?;
        self.start.validate()?;
        self.densify.validate()?;
        self.collision_labels.validate()?;
        self.roadmap.validate()?;
        self.near_goal.validate()?;
        let b = &self.robot.base;
        if !b.iter().all(|v| v.is_finite()) || b[3..].iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            bail!(
                "robot.base = {b:?} is not a pose (x, y, z, then a non-zero quaternion qw, qx, qy, qz)"
            );
        }
        let m = &self.robot.gripper_mount;
        if !m.is_empty()
            && (m.len() != 7
                || !m.iter().all(|v| v.is_finite() && v.abs() <= 1000.0)
                || m[3..].iter().map(|v| v * v).sum::<f64>() < 1e-12)
        {
            bail!(
                "robot.gripper_mount = {m:?} is not a pose (x, y, z, then a non-zero quaternion qw, qx, qy, qz), or empty"
            );
        }
        for (key, limits) in [
            ("robot.acceleration_limits", &self.robot.acceleration_limits),
            ("robot.jerk_limits", &self.robot.jerk_limits),
        ] {
            if let Some(v) = limits.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                bail!("{key} holds {v}; every limit must be a positive number");
            }
        }
        self.ik.options(0).validate()?;
        Ok(())
    }
}

/// An error naming the first array in `given` longer or shorter than the value it set in
/// `parsed` (the same configuration after parsing).
fn same_lengths(given: &toml::Table, parsed: &toml::Table, prefix: &str) -> Result<()> {
    for (key, g) in given {
        let name = format!("{prefix}{key}");
        match (g, parsed.get(key)) {
            (toml::Value::Table(g), Some(toml::Value::Table(p))) => {
                same_lengths(g, p, &format!("{name}."))?
            }
            (toml::Value::Array(g), Some(toml::Value::Array(p))) => {
                if g.len() != p.len() {
                    bail!("{name} has {} values; it takes {}", g.len(), p.len());
                }
                for (k, (gi, pi)) in g.iter().zip(p).enumerate() {
                    if let (toml::Value::Array(a), toml::Value::Array(b)) = (gi, pi)
                        && a.len() != b.len()
                    {
                        bail!("{name}[{k}] has {} values; it takes {}", a.len(), b.len());
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

fn check_count(key: &'static str, value: u64, lo: u64, hi: u64) -> Result<()> {
    nmf_core::check::holds(
        (lo..=hi).contains(&value),
        key,
        value,
        &format!("{lo} ..= {hi}"),
    )?;
    Ok(())
}

fn check(key: &str, value: f64, ok: impl Fn(f64) -> bool, range: &str) -> Result<()> {
    if value.is_finite() && ok(value) {
        Ok(())
    } else {
        bail!("{key} = {value} is out of range {range}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_defaults_match_the_code() {
        // Same keys and same values: the template documents exactly the defaults.
        let template: toml::Value = toml::from_str(DEFAULT_TOML).unwrap();
        let defaults = toml::Value::try_from(Config::default()).unwrap();
        assert_eq!(template, defaults);
        assert_eq!(Config::parse(DEFAULT_TOML).unwrap(), Config::default());
        // Every key is preceded by a comment.
        let lines: Vec<&str> = DEFAULT_TOML.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if l.contains(" = ") && !l.starts_with('#') {
                assert!(lines[i - 1].starts_with('#'), "undocumented: {l}");
            }
        }
    }

    #[test]
    fn partial_configs_keep_defaults() {
        let c = Config::parse("[sdf]\nresolution = 0.002\n").unwrap();
        assert_eq!(c.sdf.resolution, 0.002);
        assert_eq!(c.sdf.padding, 0.05);
        assert_eq!(c.gripper, GripperConfig::default());
    }

    #[test]
    fn bad_keys_and_values_name_the_key() {
        let err = |t: &str| format!("{:#}", Config::parse(t).unwrap_err());
        assert!(err("[sdf]\nresolutoin = 0.1\n").contains("resolutoin"));
        assert!(err("sed = 1\n").contains("sed"));
        assert!(err("[gripper]\nopening = 0.2\n").contains("gripper.opening"));
        assert!(err("[sdf]\nresolution = nan\n").contains("sdf.resolution"));
        assert!(err("[object]\ncloud_points = 0\n").contains("object.cloud_points"));
        assert!(err("[object]\ncloud_points = -3\n").contains("cloud_points"));
        assert!(err("[sdf]\npadding = \"wide\"\n").contains("padding"));
        assert!(err("[robot]\nbase = [0, 0, 0, 0, 0, 0, 0]\n").contains("robot.base"));
        assert!(err("[robot]\njerk_limits = [1, -2]\n").contains("robot.jerk_limits"));
        assert!(err("[ik]\nrestarts = 100000\n").contains("ik.restarts"));
        assert!(err("[grasps]\ndepths = [0.05]\n").contains("grasps.depths"));
        assert!(err("[grasps]\nanchors = 0\n").contains("grasps.anchors"));
        assert!(err("[planner]\nplanner = \"prm\"\n").contains("prm"));
        assert!(err("[planner]\nrange = 2.0\n").contains("planner.range"));
        assert!(err("[densify]\nphi = -1\n").contains("densify.phi"));
        assert!(err("[roadmap]\nradius = 0\n").contains("roadmap.radius"));
        assert!(err("[roadmap]\ncheck_spacing = -1\n").contains("roadmap.check_spacing"));
        assert!(err("[mpc]\nparticles = 1\n").contains("mpc.particles"));
        assert!(err("[cost]\ntask_every = 0\n").contains("cost.task_every"));
        assert!(err("[reach]\nspeed = [0.1, 0.01]\n").contains("reach.speed"));
        assert!(err("[trial]\nelites = 1000\n").contains("trial.elites"));
        assert!(err("[physics]\ngrip_force = 0\n").contains("physics.grip_force"));
        assert!(err("[train]\ndata_fraction = 0\n").contains("train.data_fraction"));
        assert!(err("[experiment]\nfractions = [1.5]\n").contains("experiment.fractions"));
        assert!(err("[experiment]\nanchors = []\n").contains("experiment.anchors"));
        assert!(err("[dataset]\nbounds = [[1, 0, 0], [0, 1, 1]]\n").contains("dataset.bounds"));
        // An infinite far corner once passed and left `null` in the manifest.
        assert!(err("[dataset]\nbounds = [[0, 0, 0], [1, 1, inf]]\n").contains("dataset.bounds"));
        assert!(err("[roadmap]\nstride = 0\n").contains("roadmap.stride"));
        assert!(err("[dataset]\nchunk = 0\n").contains("dataset.chunk"));
        // A fixed-size array given too many or too few values.
        let e = err("[robot]\nbase = [0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0]\n");
        assert!(e.contains("robot.base has 14 values; it takes 7"), "{e}");
        let e = err("[dataset]\nbounds = [[0, 0, 0, 5], [1, 1, 1]]\n");
        assert!(
            e.contains("dataset.bounds[0] has 4 values; it takes 3"),
            "{e}"
        );
        let e = err("[reach]\nplace_x = [0.4]\n");
        assert!(e.contains("place_x"), "{e}");
        // Sizes whose allocation would abort are errors naming the key.
        assert!(err("[model]\npoints = 10000000\n").contains("model.points"));
        assert!(err("[model]\nhidden = 100000\n").contains("model.hidden"));
        assert!(err("[model]\nlayers = 200\nhidden = 4096\n").contains("model.hidden"));
        assert!(err("[model]\nfeature = 1000000\n").contains("model.feature"));
        assert!(err("[train]\nposes_per_cloud = 1000000000\n").contains("train.poses_per_cloud"));
        assert!(err("[train]\nclouds_per_step = 100000\n").contains("train.clouds_per_step"));
    }

    mod fuzz {
        use super::*;
        use nmf_core::fuzz::{config, mutations};
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(config())]

            /// Mutations of the documented default configuration parse to a valid
            /// configuration or to an error, never a panic; what parses validates.
            #[test]
            fn config_files(bytes in mutations(DEFAULT_TOML.as_bytes().to_vec())) {
                if let Ok(c) = Config::parse(&String::from_utf8_lossy(&bytes)) {
                    prop_assert!(c.validate().is_ok());
                }
            }
        }
    }
}

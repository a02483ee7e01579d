//! The one configuration file of nmf. Every field has a default that matches the paper
//! (or, where the paper is silent, a measured choice, said so in its comment); unknown
//! keys and out-of-range values are errors that name the key.

use std::path::Path;

use crate::error::{Context, Result, invalid};
use serde::{Deserialize, Serialize};

/// The opening of `nmf config`'s documented defaults.
const HEADER: &str = "# nmf configuration. Units: metres, radians, seconds.
# Every field may be left out; the value shown is its default.
";

/// The longest line of the documented defaults.
const WIDTH: usize = 88;

/// The default configuration with every field documented, as `nmf config` prints it:
/// generated from the configuration structs (their defaults, and each field's doc
/// comment, the one place a field is documented).
pub fn documented_toml() -> String {
    let schema = schemars::schema_for!(Config);
    let root = schema.as_value();
    // The schema of a table name (dotted: a table within a section), each step's
    // reference into the definitions followed.
    let section = |name: &str| {
        name.split('.').fold(root, |s, part| {
            let s = &s["properties"][part];
            match s.get("$ref").and_then(|r| r.as_str()) {
                Some(r) => &root["$defs"][r.rsplit('/').next().unwrap_or_default()],
                None => s,
            }
        })
    };
    // The defaults in the structs' field order, as the TOML serialiser writes them; each
    // key gets its field's doc comment above it.
    let defaults =
        toml::to_string(&Config::default()).expect("the default configuration serialises");
    let mut text = String::from(HEADER);
    // The top-level keys come first; each stands apart, as each table does.
    let (mut current, mut top_level) = (root, true);
    for line in defaults.lines() {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            (current, top_level) = (section(name), false);
            text.push('\n');
        } else if let Some((key, _)) = line.split_once(" = ")
            && let Some(field) = current["properties"].get(key.trim())
        {
            if top_level {
                text.push('\n');
            }
            text.push_str(&comment(&describe(field)));
        }
        if !line.is_empty() {
            text.push_str(line);
            text.push('\n');
        }
    }
    text
}

/// A field's documentation: its doc comment, as schemars gives it (a title and a
/// description, or a description alone).
fn describe(schema: &serde_json::Value) -> String {
    ["title", "description"]
        .iter()
        .filter_map(|k| schema.get(*k).and_then(|v| v.as_str()))
        .collect::<Vec<_>>()
        .join("\n\n")
}

/// Text as TOML comment lines of at most [`WIDTH`] columns, its paragraphs kept.
fn comment(text: &str) -> String {
    let mut out = String::new();
    for paragraph in text.split("\n\n") {
        let mut line = String::from("#");
        for word in paragraph.split_whitespace() {
            if line.len() > 1 && line.len() + 1 + word.len() > WIDTH {
                out.push_str(&line);
                out.push('\n');
                line = String::from("#");
            }
            line.push(' ');
            line.push_str(word);
        }
        out.push_str(&line);
        out.push('\n');
    }
    out
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Seed of every random process, unless a command's --seed overrides it. The same seed
    /// and configuration give the same output bytes.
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
    /// The simulated depth camera of partial clouds (`train.partial_clouds`, the
    /// evaluations' `--cloud camera`).
    pub camera: nmf_core::camera::Camera,
    pub experiment: ExperimentConfig,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    /// `nmf experiment`: the paper's ablations on one object. Each variant is this
    /// configuration with one field changed; it gets a dataset of this many trajectories
    /// (the default recipe's: `nmf generate --trajectories 100000`), a training as `nmf
    /// train` trains (train.epochs) and reach.steps-step reaching episodes, ...
    pub trajectories: u64,
    /// ... this many learned ones per setting (static, moving), beside the oracle's on the
    /// same episodes.
    pub episodes: usize,
    /// train.data_fraction of each variant of `nmf experiment fraction` (paper: 5, 10, 100 %).
    pub fractions: Vec<f64>,
    /// grasps.anchors of each variant of `nmf experiment anchors` (paper: 2, 16, 32).
    pub anchors: Vec<usize>,
    /// Planners of `nmf experiment planner`, as `nmf generate --planner`: "rrt" is plain RRT
    /// with goal bias and no shortcutting (the paper's), "rrt-connect" is RRT-Connect with
    /// planner.shortcut_attempts shortcuts.
    pub planners: Vec<nmf_plan::PlannerKind>,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            trajectories: 100_000,
            episodes: 20,
            fractions: vec![0.05, 0.1, 1.0],
            anchors: vec![2, 16, 32],
            planners: vec![
                nmf_plan::PlannerKind::Rrt,
                nmf_plan::PlannerKind::RrtConnect,
            ],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// Trajectory slots of `nmf generate` (--trajectories overrides); each slot yields one
    /// trajectory unless all its attempts fail (counted in the manifest).
    pub trajectories: u64,
    /// Attempts per slot: a random goal, a start near it, a plan, densification.
    pub retries: usize,
    /// Slots per Parquet file; also the unit of --resume and of sharding.
    pub chunk: u64,
    /// Where on the table (world x, y; the robot base is at the origin) the object stands, in
    /// its stable pose grasps.stable_pose.
    pub place: [f64; 2],
    /// Bounds of the gripper's TCP while planning (world frame): [min, max] corners.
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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GraspsConfig {
    /// Coulomb friction coefficient μ at the finger pads; the friction cone's half angle is
    /// atan μ.
    pub friction: f64,
    /// Surface points sampled as first contacts.
    pub samples: usize,
    /// Approach directions tried about each grasp axis (evenly spaced, random offset).
    pub approaches: usize,
    /// How far the gripper is pushed onto the object past the centred grasp (m; positive
    /// brings the contacts nearer the palm). Each must keep the contacts on the finger pads,
    /// which run from 19 mm before the TCP to 9 mm past it.
    pub depths: Vec<f64>,
    /// Narrowest accepted grasp (m).
    pub min_width: f64,
    /// Anchor grasps K, picked by farthest point sampling; the goal set has 2K poses, each
    /// anchor and its 180° flip about the gripper z axis (paper: 16).
    pub anchors: usize,
    /// Anchors only among the grasps that hold in the [physics] trial with the hand straight
    /// in from trial.pregrasp (the test of `nmf grasps --physics` and of the oracle's grasps):
    /// an antipodal grasp may still drop or slip the object when lifted, and the learned
    /// cost leads the hand to the anchors. false: any antipodal grasp (the paper's).
    pub anchors_hold: bool,
    /// With anchors_hold, an anchor must also hold at this many perturbations of it (the
    /// grasp trials' robustness test: the TCP moved trial.perturb_translation and turned
    /// trial.perturb_rotation_deg, in directions drawn from a fixed seed): a grasp that
    /// holds only where it is slips once the hand closes a millimetre off it (see
    /// BENCHMARKS.md). 0: only the grasp itself.
    pub anchors_robust: usize,
    /// Stable pose the object rests in while grasps are checked against the table
    /// (0: the most likely; `nmf grasps` lists them).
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
            anchors_robust: 6,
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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF of the arm (a serial chain of revolute, continuous, prismatic and fixed joints);
    /// empty for the built-in Franka Panda with the Franka hand.
    pub urdf: String,
    /// Tip link, whose frame is the TCP; empty for the chain's only leaf (built-in: nmf_tcp).
    pub tip: String,
    /// Link that carries the open gripper's collision spheres; empty for nmf_gripper when the
    /// chain has that link (the built-in Panda does), else none.
    pub gripper_link: String,
    /// Where the Franka hand sits on another arm: the gripper frame in the tip link's frame,
    /// x, y, z, qw, qx, qy, qz (a flange adapter); the hand's links nmf_gripper (with its
    /// spheres) and nmf_tcp (the TCP) are added there. Empty: no hand is mounted.
    pub gripper_mount: Vec<f64>,
    /// Directories where the URDF's `package://NAME/...` meshes are looked for, before the
    /// directories above the URDF and those of ROS_PACKAGE_PATH: each is the package NAME
    /// or holds it. Relative mesh paths are taken from the URDF's directory.
    pub packages: Vec<String>,
    /// Pose of the robot base in the world frame: x, y, z, qw, qx, qy, qz. The table top is
    /// the plane z = 0 of the world.
    pub base: [f64; 7],
    /// Joint acceleration limits (rad/s² or m/s²), one per joint; Franka's datasheet ddq_max.
    pub acceleration_limits: Vec<f64>,
    /// Joint jerk limits (rad/s³ or m/s³), one per joint; Franka's datasheet dddq_max.
    pub jerk_limits: Vec<f64>,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            tip: String::new(),
            gripper_link: String::new(),
            gripper_mount: Vec::new(),
            packages: Vec::new(),
            base: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            acceleration_limits: nmf_robot::PANDA_ACCELERATION_LIMITS.to_vec(),
            jerk_limits: vec![7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    /// Largest accepted TCP position error (m).
    pub position_tolerance: f64,
    /// Largest accepted TCP rotation error (degrees).
    pub rotation_tolerance_deg: f64,
    /// Damped-least-squares iterations per attempt.
    pub max_iterations: usize,
    /// Damping λ of the least-squares step (J Jᵀ + λ² I)⁻¹.
    pub damping: f64,
    /// Largest joint change per iteration (rad or m).
    pub max_step: f64,
    /// Attempts from random configurations after the seeded attempt fails.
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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    /// Opening (m) between the finger pads of the open Franka hand used for collision
    /// checks: 0 ..= 0.08 (the hand's full stroke, as in the paper's grasp data).
    pub opening: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectConfig {
    /// Points of `nmf objects sample` (the encoders' input size is model.points).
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
            .map_err(|e| crate::Error::io(path, e))
            .context("cannot read the config")?;
        Config::parse(&text).with_context(|| format!("invalid config {}", path.display()))
    }

    /// Parses and validates configuration text.
    pub fn parse(text: &str) -> Result<Config> {
        let config: Config = toml::from_str(text)?;
        // serde fills a fixed-size array from the first elements of a longer one; every
        // array given must have the length of the value it sets.
        let given: toml::Table = toml::from_str(text)?;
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
            invalid!(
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
        check_count("grasps.anchors_robust", g.anchors_robust as u64, 0, 100)?;
        if let Some(d) = g.depths.iter().find(|d| !(-0.0088..=0.019).contains(*d)) {
            invalid!(
                "grasps.depths holds {d}, which moves the contacts off the finger pads (-0.0088 ..= 0.019 m)"
            );
        }
        self.model.validate()?;
        self.train.validate()?;
        self.camera.validate()?;
        self.mpc.validate()?;
        self.cost.validate()?;
        self.reach.validate()?;
        self.trial.validate()?;
        self.physics.validate()?;
        let e = &self.experiment;
        if e.trajectories == 0 || e.episodes == 0 {
            invalid!("experiment.trajectories and experiment.episodes must be at least 1");
        }
        if let Some(f) = e.fractions.iter().find(|f| !(**f > 0.0 && **f <= 1.0)) {
            invalid!("experiment.fractions holds {f}; each must be in (0, 1]");
        }
        if let Some(a) = e.anchors.iter().find(|a| !(1..=100_000).contains(*a)) {
            invalid!("experiment.anchors holds {a}; each must be in 1 ..= 100000");
        }
        for (key, empty) in [
            ("fractions", e.fractions.is_empty()),
            ("anchors", e.anchors.is_empty()),
            ("planners", e.planners.is_empty()),
        ] {
            if empty {
                invalid!("experiment.{key} is empty; give at least one variant");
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
            invalid!(
                "robot.base = {b:?} is not a pose (x, y, z, then a non-zero quaternion qw, qx, qy, qz)"
            );
        }
        let m = &self.robot.gripper_mount;
        if !m.is_empty()
            && (m.len() != 7
                || !m.iter().all(|v| v.is_finite() && v.abs() <= 1000.0)
                || m[3..].iter().map(|v| v * v).sum::<f64>() < 1e-12)
        {
            invalid!(
                "robot.gripper_mount = {m:?} is not a pose (x, y, z, then a non-zero quaternion qw, qx, qy, qz), or empty"
            );
        }
        for (key, limits) in [
            ("robot.acceleration_limits", &self.robot.acceleration_limits),
            ("robot.jerk_limits", &self.robot.jerk_limits),
        ] {
            if let Some(v) = limits.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                invalid!("{key} holds {v}; every limit must be a positive number");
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
                    invalid!("{name} has {} values; it takes {}", g.len(), p.len());
                }
                for (k, (gi, pi)) in g.iter().zip(p).enumerate() {
                    if let (toml::Value::Array(a), toml::Value::Array(b)) = (gi, pi)
                        && a.len() != b.len()
                    {
                        invalid!("{name}[{k}] has {} values; it takes {}", a.len(), b.len());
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
        invalid!("{key} = {value} is out of range {range}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_defaults_are_the_defaults_and_document_every_key() {
        let text = documented_toml();
        // Same keys and same values: the text gives exactly the defaults.
        let template: toml::Value = toml::from_str(&text).unwrap();
        let defaults = toml::Value::try_from(Config::default()).unwrap();
        assert_eq!(template, defaults);
        assert_eq!(Config::parse(&text).unwrap(), Config::default());
        // Every key is preceded by a comment that says something, and no line is long.
        let lines: Vec<&str> = text.lines().collect();
        let mut keys = 0;
        for (i, l) in lines.iter().enumerate() {
            assert!(
                !l.starts_with('#') || l.chars().count() <= WIDTH,
                "too long: {l}"
            );
            if l.contains(" = ") && !l.starts_with('#') {
                keys += 1;
                assert!(
                    lines[i - 1].starts_with("# ") && lines[i - 1].len() > 3,
                    "undocumented: {l}"
                );
            }
        }
        assert!(keys > 150, "{keys} keys");
        // A documented field of a stage crate's section, in its own words.
        assert!(text.contains("# Steps of the horizon (STORM: 30).\nhorizon = 30\n"));
    }

    #[test]
    fn comments_wrap_and_keep_paragraphs() {
        let c = comment(&format!("{}\n\nshort", "word ".repeat(40)));
        let lines: Vec<&str> = c.lines().collect();
        assert!(
            lines
                .iter()
                .all(|l| l.chars().count() <= WIDTH && l.starts_with("# "))
        );
        assert_eq!(lines.last(), Some(&"# short"));
        assert!(lines.len() >= 4);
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
        let err = |t: &str| nmf_core::explain(&Config::parse(t).unwrap_err());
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
        assert!(err("[roadmap]\nquery_stride = 0\n").contains("roadmap.query_stride"));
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
            fn config_files(bytes in mutations(documented_toml().into_bytes())) {
                if let Ok(c) = Config::parse(&String::from_utf8_lossy(&bytes)) {
                    prop_assert!(c.validate().is_ok());
                }
            }
        }
    }
}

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
# Points in an object's point cloud, the input of the point-cloud encoder (paper: 1,024).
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
# Stable pose the object rests in while grasps are checked against the table
# (0: the most likely; `nmf grasps` lists them).
stable_pose = 0

[robot]
# URDF of the arm (a serial chain of revolute, continuous, prismatic and fixed joints);
# empty for the built-in Franka Panda with the Franka hand.
urdf = ""
# Tip link, whose frame is the TCP; empty for the chain's only leaf (built-in: nmf_tcp).
tip = ""
# Link that carries the open gripper's collision spheres; empty for nmf_gripper when the
# chain has that link (the built-in Panda does), else none.
gripper_link = ""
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
"#;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub seed: u64,
    pub gripper: GripperConfig,
    pub object: ObjectConfig,
    pub sdf: SdfConfig,
    pub grasps: GraspsConfig,
    pub robot: RobotConfig,
    pub ik: IkConfig,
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
            stable_pose: 0,
        }
    }
}

impl GraspsConfig {
    /// The sampler's settings, with the grid spacing of `[sdf]` and `seed`.
    pub fn sampler(&self, sdf_resolution: f64, seed: u64) -> nmf_grasp::GraspConfig {
        nmf_grasp::GraspConfig {
            friction: self.friction,
            samples: self.samples,
            approaches: self.approaches,
            depths: self.depths.clone(),
            min_width: self.min_width,
            sdf_resolution,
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
            base: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            acceleration_limits: vec![15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SdfConfig {
    pub resolution: f64,
    pub padding: f64,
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

impl Default for SdfConfig {
    fn default() -> Self {
        SdfConfig {
            resolution: 0.004,
            padding: 0.05,
        }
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
        check(
            "grasps.friction",
            g.friction,
            |v| v > 0.0 && v <= 10.0,
            "(0, 10]",
        )?;
        check(
            "grasps.min_width",
            g.min_width,
            |v| (0.0..max).contains(&v),
            &format!("0 ..< {max}"),
        )?;
        for (key, v, hi) in [
            ("grasps.samples", g.samples, 10_000_000),
            ("grasps.approaches", g.approaches, 360),
            ("grasps.anchors", g.anchors, 100_000),
        ] {
            if !(1..=hi).contains(&v) {
                bail!("{key} = {v} is out of range 1 ..= {hi}");
            }
        }
        if g.depths.is_empty() {
            bail!("grasps.depths is empty; give at least one depth");
        }
        if let Some(d) = g.depths.iter().find(|d| !(-0.0088..=0.019).contains(*d)) {
            bail!(
                "grasps.depths holds {d}, which moves the contacts off the finger pads (-0.0088 ..= 0.019 m)"
            );
        }
        let b = &self.robot.base;
        if !b.iter().all(|v| v.is_finite()) || b[3..].iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            bail!(
                "robot.base = {b:?} is not a pose (x, y, z, then a non-zero quaternion qw, qx, qy, qz)"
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
        let ik = &self.ik;
        check(
            "ik.position_tolerance",
            ik.position_tolerance,
            |v| v > 0.0 && v <= 0.1,
            "(0, 0.1]",
        )?;
        check(
            "ik.rotation_tolerance_deg",
            ik.rotation_tolerance_deg,
            |v| v > 0.0 && v <= 45.0,
            "(0, 45]",
        )?;
        check(
            "ik.damping",
            ik.damping,
            |v| (0.0..=10.0).contains(&v),
            "0 ..= 10",
        )?;
        check(
            "ik.max_step",
            ik.max_step,
            |v| v > 0.0 && v <= 10.0,
            "(0, 10]",
        )?;
        if !(1..=100_000).contains(&ik.max_iterations) {
            bail!(
                "ik.max_iterations = {} is out of range 1 ..= 100000",
                ik.max_iterations
            );
        }
        if ik.restarts > 10_000 {
            bail!("ik.restarts = {} is out of range 0 ..= 10000", ik.restarts);
        }
        Ok(())
    }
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
    }
}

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
"#;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub seed: u64,
    pub gripper: GripperConfig,
    pub object: ObjectConfig,
    pub sdf: SdfConfig,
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
    }
}

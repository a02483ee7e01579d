//! Every number of the controller, with STORM's Franka reacher defaults where it has one.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// MPPI over joint accelerations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MppiConfig {
    /// MPPI in joint space over joint accelerations (STORM's Franka reacher where it has a
    /// number). Sampled acceleration sequences per control step (STORM: 500). Each costs
    /// horizon / cost.task_every poses through both fields, and a step has 20 ms: the
    /// step's time and how fewer particles reach are in BENCHMARKS.md.
    pub particles: usize,
    /// Steps of the horizon (STORM: 30).
    pub horizon: usize,
    /// Step length (s) of the first half of the horizon; also the control and simulation
    /// period (50 Hz).
    pub dt: f64,
    /// Step length (s) the second half of the horizon ramps up to (a 2.04 s look-ahead).
    pub dt_last: f64,
    /// B-spline knots per joint of the Halton noise over the horizon.
    pub knots: usize,
    /// Discount of the cost along the horizon.
    pub gamma: f64,
    /// Temperature of the exponential sample weights.
    pub temperature: f64,
    /// Step size of the mean update.
    pub step_size: f64,
    /// Variance of the acceleration noise per joint ((rad/s²)²).
    pub covariance: f64,
    /// Share of the samples that apply zero acceleration.
    pub zero_fraction: f64,
    /// Updates of the mean per control step.
    pub iterations: usize,
    /// Seed of the (fixed) noise samples: the run's seed, not a config key.
    #[serde(skip)]
    pub seed: u64,
}

impl Default for MppiConfig {
    fn default() -> Self {
        MppiConfig {
            particles: 500,
            horizon: 30,
            dt: 0.02,
            dt_last: 0.2,
            knots: 5,
            gamma: 0.98,
            temperature: 1.0,
            step_size: 0.98,
            covariance: 0.005,
            zero_fraction: 0.02,
            iterations: 1,
            seed: 0,
        }
    }
}

/// Weights and parameters of the cost terms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CostConfig {
    /// Weight of the task cost: the learned grasp cost V + w_c [p >= tau] (metres of path
    /// length), or the oracle's pose reaching (metres).
    pub task: f64,
    /// The task cost is evaluated at every task_every-th horizon step and the last: a step
    /// evaluates particles x horizon / task_every poses through both fields (~5 us a pose
    /// on two cores with the default 8 x 128 heads). Sparser than 3 steps reaches poorly
    /// (the plan defers the approach to the unevaluated long steps).
    pub task_every: usize,
    /// Weight w_c of the collision indicator inside the grasp cost, and its threshold tau.
    pub grasp_collision: f64,
    /// Threshold tau on the predicted collision probability.
    pub grasp_threshold: f64,
    /// Arithmetic of the fields' hidden layers in the rollouts' grasp cost: "f32", or
    /// "bf16" (bfloat16 weights and inputs, float32 sums: the fields in about half the
    /// time on CPUs with AVX-512 BF16, float32 elsewhere; V-hat within 0.2 mm of float32
    /// for 99 % of poses near a grasp, BENCHMARKS.md). The grasp search and the descent
    /// guide's gradient stay float32.
    pub precision: nmf_model::Precision,
    /// In the controller, the hand also counts as in collision where the exact
    /// gripper-object check on the object's mesh says so (the evaluations know the mesh;
    /// the static trials' grasp search does not use it); false: the learned collision
    /// field alone, as in the paper.
    pub grasp_geometry: bool,
    /// Weight of the stop cost: joint speed a stop_deceleration share of the acceleration
    /// limit could not bring to rest before the horizon ends (squared excess). Heavier
    /// stop costs let the arm drift off a goal it reached (BENCHMARKS.md: 1 holds best).
    pub stop: f64,
    /// Share of the acceleration limit the stop cost assumes for braking.
    pub stop_deceleration: f64,
    /// Weight of the joint-limit cost (linear excess past the margins).
    pub joint_limits: f64,
    /// Margin (rad) inside the position limits where the joint-limit cost starts.
    pub limit_margin: f64,
    /// Share of the velocity limit above which the joint-limit cost starts.
    pub velocity_fraction: f64,
    /// Cost of a sample state in self-collision (sphere model).
    pub self_collision: f64,
    /// Cost of a sample state whose arm spheres touch the table or the object (the gripper's
    /// contact with the object is the learned collision field's).
    pub world_collision: f64,
    /// Collision and manipulability terms are checked at every collision_every-th horizon
    /// step and the last.
    pub collision_every: usize,
    /// Weight of the manipulability cost, (t - m) / t below t = manipulability_threshold of
    /// m = sqrt(det(J J^T)).
    pub manipulability: f64,
    /// Manipulability threshold t (STORM: 0.1 for its normalisation).
    pub manipulability_threshold: f64,
    /// Oracle pose reaching: weight of the rotation part (keypoint distance about the TCP)
    /// beside the TCP translation.
    pub reach_rotation: f64,
    /// Carry the object along the horizon at the velocity observed between the last two
    /// control steps, so a moving object is reached where it will be (false: where it is
    /// now, as in the paper).
    pub predict_motion: bool,
    /// The learned controller also samples, each step, one plan that descends the learned
    /// path length: the hand along -grad V at min(guide_speed, C / guide_time_constant)
    /// (m/s; C the grasp cost), through the arm's damped least-squares inverse (0: off,
    /// noise samples only, as in the paper). Noise alone stalls a few centimetres from a
    /// grasp, where the way down is narrow; the weighting takes the plan only where it
    /// costs less.
    pub guide_speed: f64,
    /// Time constant (s) of that descent: the speed falls with the cost near a grasp.
    pub guide_time_constant: f64,
}

impl Default for CostConfig {
    fn default() -> Self {
        CostConfig {
            task: 100.0,
            task_every: 3,
            grasp_collision: 1.0,
            grasp_threshold: 0.25,
            precision: nmf_model::Precision::F32,
            grasp_geometry: true,
            stop: 1.0,
            stop_deceleration: 0.5,
            joint_limits: 1000.0,
            limit_margin: 0.1,
            velocity_fraction: 0.9,
            self_collision: 1000.0,
            world_collision: 1000.0,
            collision_every: 5,
            manipulability: 10.0,
            manipulability_threshold: 0.05,
            reach_rotation: 3.0,
            predict_motion: true,
            guide_speed: 0.1,
            guide_time_constant: 0.5,
        }
    }
}

/// Whether MPPI takes `covariance` as a noise variance: in (0, 100] (rad/s²)².
pub fn valid_covariance(covariance: f64) -> bool {
    covariance > 0.0 && covariance <= 100.0
}

fn check(name: &str, ok: bool, want: &str, value: impl std::fmt::Debug) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::Config(format!("{name} = {value:?} must be {want}")))
    }
}

impl MppiConfig {
    pub fn validate(&self) -> Result<()> {
        check(
            "mpc.particles",
            (2..=100_000).contains(&self.particles),
            "2 ..= 100000",
            self.particles,
        )?;
        check(
            "mpc.horizon",
            (2..=1000).contains(&self.horizon),
            "2 ..= 1000",
            self.horizon,
        )?;
        check(
            "mpc.dt",
            self.dt > 0.0 && self.dt <= 1.0,
            "in (0, 1]",
            self.dt,
        )?;
        check(
            "mpc.dt_last",
            self.dt_last >= self.dt && self.dt_last <= 10.0,
            "in [dt, 10]",
            self.dt_last,
        )?;
        check(
            "mpc.knots",
            (2..=self.horizon).contains(&self.knots),
            "2 ..= horizon",
            self.knots,
        )?;
        check(
            "mpc.gamma",
            self.gamma > 0.0 && self.gamma <= 1.0,
            "in (0, 1]",
            self.gamma,
        )?;
        check(
            "mpc.temperature",
            self.temperature > 0.0 && self.temperature.is_finite(),
            "positive",
            self.temperature,
        )?;
        check(
            "mpc.step_size",
            self.step_size > 0.0 && self.step_size <= 1.0,
            "in (0, 1]",
            self.step_size,
        )?;
        check(
            "mpc.covariance",
            valid_covariance(self.covariance),
            "in (0, 100]",
            self.covariance,
        )?;
        check(
            "mpc.zero_fraction",
            (0.0..0.5).contains(&self.zero_fraction),
            "in [0, 0.5)",
            self.zero_fraction,
        )?;
        check(
            "mpc.iterations",
            (1..=100).contains(&self.iterations),
            "1 ..= 100",
            self.iterations,
        )
    }

    /// The step lengths of the horizon: `dt` for the first half, then a linear ramp to
    /// `dt_last` at the last step.
    pub fn step_lengths(&self) -> Vec<f64> {
        let half = self.horizon / 2;
        (0..self.horizon)
            .map(|t| {
                if t < half || self.horizon - half < 2 {
                    self.dt
                } else {
                    let f = (t - half + 1) as f64 / (self.horizon - half) as f64;
                    self.dt + f * (self.dt_last - self.dt)
                }
            })
            .collect()
    }
}

impl CostConfig {
    pub fn validate(&self) -> Result<()> {
        let weights = [
            ("cost.task", self.task),
            ("cost.grasp_collision", self.grasp_collision),
            ("cost.stop", self.stop),
            ("cost.joint_limits", self.joint_limits),
            ("cost.self_collision", self.self_collision),
            ("cost.world_collision", self.world_collision),
            ("cost.manipulability", self.manipulability),
            ("cost.reach_rotation", self.reach_rotation),
        ];
        for (name, w) in weights {
            check(name, w >= 0.0 && w.is_finite(), "finite and >= 0", w)?;
        }
        check(
            "cost.task_every",
            self.task_every >= 1,
            ">= 1",
            self.task_every,
        )?;
        check(
            "cost.collision_every",
            self.collision_every >= 1,
            ">= 1",
            self.collision_every,
        )?;
        check(
            "cost.grasp_threshold",
            (0.0..=1.0).contains(&self.grasp_threshold),
            "in [0, 1]",
            self.grasp_threshold,
        )?;
        check(
            "cost.stop_deceleration",
            self.stop_deceleration > 0.0 && self.stop_deceleration <= 1.0,
            "in (0, 1]",
            self.stop_deceleration,
        )?;
        check(
            "cost.limit_margin",
            (0.0..=1.0).contains(&self.limit_margin),
            "in [0, 1]",
            self.limit_margin,
        )?;
        check(
            "cost.velocity_fraction",
            self.velocity_fraction > 0.0 && self.velocity_fraction <= 1.0,
            "in (0, 1]",
            self.velocity_fraction,
        )?;
        check(
            "cost.manipulability_threshold",
            (0.0..=10.0).contains(&self.manipulability_threshold),
            "in [0, 10]",
            self.manipulability_threshold,
        )?;
        check(
            "cost.guide_speed",
            (0.0..=10.0).contains(&self.guide_speed),
            "in [0, 10]",
            self.guide_speed,
        )?;
        check(
            "cost.guide_time_constant",
            self.guide_time_constant > 0.0 && self.guide_time_constant <= 100.0,
            "in (0, 100]",
            self.guide_time_constant,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_horizon_is_fine_first_then_ramps_to_dt_last() {
        let c = MppiConfig::default();
        let dts = c.step_lengths();
        assert_eq!(dts.len(), 30);
        assert!(dts[..15].iter().all(|&d| d == 0.02));
        assert!((dts[29] - 0.2).abs() < 1e-12);
        assert!(dts.windows(2).all(|w| w[1] >= w[0]));
        // 15 × 0.02 + Σ_{i=1}^{15} (0.02 + 0.18 i / 15) = 2.04 s of look-ahead.
        assert!((dts.iter().sum::<f64>() - 2.04).abs() < 1e-9);
    }
}

//! Every number of the controller, with STORM's Franka reacher defaults where it has one.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// MPPI over joint accelerations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MppiConfig {
    /// Sampled acceleration sequences per control step (STORM: 500; 256 here, as each
    /// costs `horizon / task_every` poses through the learned fields on the CPU, and a
    /// 50 Hz step has 20 ms; 128 held a goal worse: BENCHMARKS.md).
    pub particles: usize,
    /// Steps of the horizon (STORM: 30).
    pub horizon: usize,
    /// Step length of the first half of the horizon (s; also the control period).
    pub dt: f64,
    /// Step length the second half ramps up to, linearly (s).
    pub dt_last: f64,
    /// B-spline knots per joint of the Halton noise over the horizon.
    pub knots: usize,
    /// Discount of the cost along the horizon (STORM: 0.98).
    pub gamma: f64,
    /// Temperature λ of the exponential weights (STORM: 1.0).
    pub temperature: f64,
    /// Step size of the mean update (STORM: 0.98).
    pub step_size: f64,
    /// Variance of the acceleration noise, per joint ((rad/s²)²).
    pub covariance: f64,
    /// Share of the particles that apply zero acceleration (the "null action").
    pub zero_fraction: f64,
    /// Updates of the mean per control step (STORM: 1).
    pub iterations: usize,
    /// Seed of the (fixed) noise samples: the run's seed, not a config key.
    #[serde(skip)]
    pub seed: u64,
}

impl Default for MppiConfig {
    fn default() -> Self {
        MppiConfig {
            particles: 256,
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostConfig {
    /// Weight of the task cost: the learned grasp cost, or the oracle's pose reaching.
    pub task: f64,
    /// The task cost is evaluated at every `task_every`-th horizon step (and the last):
    /// a pose through both default 8 × 128 heads costs ~5 µs on two cores (the paper's
    /// 20 × 256, ~60 µs), and a step evaluates `particles × horizon / task_every` poses.
    /// Sparse evaluation reaches poorly: the plan defers the approach to the steps it
    /// does not see.
    pub task_every: usize,
    /// Weight w_c of the collision indicator inside the grasp cost, and its threshold τ.
    pub grasp_collision: f64,
    pub grasp_threshold: f64,
    /// Where the controller knows the object's mesh (the grasp trials and the reach
    /// episodes do), the hand counts as in collision inside the grasp cost it drives on
    /// also where the exact gripper–object check says so, not only where p̂ ≥ τ: near
    /// the goals the collision field gives p̂ < τ to poses a few millimetres into the
    /// object, and a controller on it alone pushes a moving object with the palm. The
    /// static trials' grasp search ranks poses by the learned fields alone. Off: the
    /// paper's cost, the learned fields alone.
    pub grasp_geometry: bool,
    /// Weight of the stop cost: a joint faster than `stop_deceleration` × its
    /// acceleration limit could stop before the horizon ends. 1: at 10 (and more so
    /// at 100) the learned controller drifted off goals it had reached.
    pub stop: f64,
    pub stop_deceleration: f64,
    /// Weight of the joint-limit cost: positions within `limit_margin` (rad) of a limit,
    /// speeds above `velocity_fraction` of the limit.
    pub joint_limits: f64,
    pub limit_margin: f64,
    pub velocity_fraction: f64,
    /// Weights of self-collision and of collision of the arm's spheres with the table
    /// and the object, checked at every `collision_every`-th horizon step (and the
    /// last). The gripper's contact with the object is the learned collision field's.
    pub self_collision: f64,
    pub world_collision: f64,
    pub collision_every: usize,
    /// Weight of the manipulability cost, positive below `manipulability_threshold` of
    /// √det(J Jᵀ) (STORM: 0.1), at the collision steps.
    pub manipulability: f64,
    pub manipulability_threshold: f64,
    /// Weight of the rotation part of the oracle's pose-reaching cost relative to its
    /// translation (both as keypoint distance, metres).
    pub reach_rotation: f64,
    /// Carry the target along the horizon at the velocity observed between the last two
    /// control steps (a moving object is reached where it will be, not where it was);
    /// off, every horizon step sees the object where it is now, as in the paper.
    pub predict_motion: bool,
}

impl Default for CostConfig {
    fn default() -> Self {
        CostConfig {
            task: 100.0,
            task_every: 3,
            grasp_collision: 1.0,
            grasp_threshold: 0.25,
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

//! A run's summary: the error curves over time across episodes, final errors, reach
//! rates, collision and violation counts; and, apart, its control-step latency.

use serde::{Deserialize, Serialize};

use nmf_model::metrics::quantile;

use crate::{EpisodeResult, ReachConfig};

/// One error over time across episodes: at each step the mean, median and the 25th and
/// 75th percentiles (the plots' band).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    pub mean: Vec<f64>,
    pub median: Vec<f64>,
    pub p25: Vec<f64>,
    pub p75: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub episodes: usize,
    pub steps: usize,
    pub dt: f64,
    /// Thresholds of "reached" (at the last step; no collision there).
    pub reach_translation: f64,
    pub reach_rotation_deg: f64,
    pub reached: usize,
    pub reached_rate: f64,
    /// Within the thresholds at the last step, collision or not.
    pub within_thresholds: usize,
    pub final_translation_error: Stats,
    pub final_rotation_error_deg: Stats,
    pub translation_error: Curve,
    pub rotation_error_deg: Curve,
    /// Episodes whose last step has a collision (gripper with object or table; arm with
    /// table or object), and steps in collision over all episodes.
    pub collisions_at_end: usize,
    pub gripper_collision_steps: usize,
    pub arm_collision_steps: usize,
    pub limit_violation_steps: usize,
    pub discarded_samples: usize,
}

/// Control-step wall time over a run (not part of [`Summary`], which is the same bytes
/// for the same seed and configuration).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    pub steps: usize,
    pub control_median_seconds: f64,
    pub control_p99_seconds: f64,
    /// Share of the control time spent in the task cost (the model, for the learned
    /// controller).
    pub task_share: f64,
}

/// The control-step latency of a run.
pub fn timing(results: &[EpisodeResult]) -> Timing {
    let all = || results.iter().flat_map(|r| &r.steps);
    let mut control: Vec<f64> = all().map(|s| s.control_seconds).collect();
    let total: f64 = control.iter().sum();
    let task: f64 = all().map(|s| s.task_seconds).sum();
    Timing {
        steps: control.len(),
        control_median_seconds: quantile(&mut control, 0.5),
        control_p99_seconds: quantile(&mut control, 0.99),
        task_share: if total > 0.0 { task / total } else { 0.0 },
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub mean: f64,
    pub median: f64,
}

fn stats(mut v: Vec<f64>) -> Stats {
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    Stats {
        mean,
        median: quantile(&mut v, 0.5),
    }
}

fn curve(results: &[EpisodeResult], steps: usize, f: impl Fn(&crate::StepRecord) -> f64) -> Curve {
    let mut c = Curve::default();
    for s in 0..steps {
        let mut v: Vec<f64> = results
            .iter()
            .filter_map(|r| r.steps.get(s))
            .map(&f)
            .collect();
        c.mean.push(v.iter().sum::<f64>() / v.len().max(1) as f64);
        c.median.push(quantile(&mut v, 0.5));
        c.p25.push(quantile(&mut v, 0.25));
        c.p75.push(quantile(&mut v, 0.75));
    }
    c
}

/// Summarises the episodes of one run.
pub fn summarise(results: &[EpisodeResult], config: &ReachConfig, dt: f64) -> Summary {
    let steps = results.iter().map(|r| r.steps.len()).max().unwrap_or(0);
    let all = || results.iter().flat_map(|r| &r.steps);
    let finals = |f: fn(&crate::StepRecord) -> f64| {
        stats(
            results
                .iter()
                .filter_map(|r| r.steps.last())
                .map(f)
                .collect(),
        )
    };
    let reached = results.iter().filter(|r| r.reached).count();
    Summary {
        episodes: results.len(),
        steps,
        dt,
        reach_translation: config.reach_translation,
        reach_rotation_deg: config.reach_rotation_deg,
        reached,
        reached_rate: reached as f64 / results.len().max(1) as f64,
        within_thresholds: results.iter().filter(|r| r.within_thresholds).count(),
        final_translation_error: finals(|s| s.translation_error),
        final_rotation_error_deg: finals(|s| s.rotation_error_deg),
        translation_error: curve(results, steps, |s| s.translation_error),
        rotation_error_deg: curve(results, steps, |s| s.rotation_error_deg),
        collisions_at_end: results.iter().filter(|r| r.collision_at_end).count(),
        gripper_collision_steps: all().filter(|s| s.gripper_collision).count(),
        arm_collision_steps: all().filter(|s| s.arm_collision).count(),
        limit_violation_steps: all().filter(|s| s.limit_violation).count(),
        discarded_samples: all().map(|s| s.discarded).sum(),
    }
}

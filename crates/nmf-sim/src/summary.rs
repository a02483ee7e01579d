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
    /// Wilson score interval of the reach rate at 95 %.
    pub reached_interval: [f64; 2],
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

/// The 95 % Wilson score interval of a rate of `successes` in `trials` (the interval a
/// binomial proportion gets when trials are few: never outside [0, 1], not empty at 0 or
/// at `trials`); [0, 1] for no trials.
pub fn wilson_interval(successes: usize, trials: usize) -> [f64; 2] {
    if trials == 0 {
        return [0.0, 1.0];
    }
    const Z: f64 = 1.959_963_984_540_054;
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = Z * Z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    [(centre - half).max(0.0), (centre + half).min(1.0)]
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
        reached_interval: wilson_interval(reached, results.len()),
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

#[cfg(test)]
mod tests {
    use super::wilson_interval;

    #[test]
    fn wilson_intervals_match_the_textbook_values() {
        // 7 of 10: 0.397 .. 0.892 (Wilson 1927; Newcombe 1998, method 3).
        let [lo, hi] = wilson_interval(7, 10);
        assert!(
            (lo - 0.3968).abs() < 1e-3 && (hi - 0.8922).abs() < 1e-3,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson_interval(0, 20);
        assert!(lo == 0.0 && (hi - 0.1611).abs() < 1e-3, "{hi}");
        let [lo, hi] = wilson_interval(20, 20);
        assert!(
            (lo - 0.8389).abs() < 1e-3 && (hi - 1.0).abs() < 1e-12,
            "{lo}"
        );
        assert_eq!(wilson_interval(0, 0), [0.0, 1.0]);
    }
}

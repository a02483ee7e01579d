//! MPPI in joint space (STORM-style): sample acceleration sequences around a mean, roll
//! them out with a double integrator, weight them by exp(−cost/λ), move the mean.

use std::time::Instant;

use nmf_core::{Gripper, Pose};
use nmf_robot::{Robot, WorldSpheres};
use rayon::prelude::*;

use crate::cost::{World, configuration_cost, state_cost};
use crate::noise::HaltonKnots;
use crate::{CostConfig, Error, MppiConfig, Result, TaskCost};

/// Joint positions and velocities.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
}

/// What one control step did.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// The acceleration to apply now (within the limits).
    pub action: Vec<f64>,
    /// Samples whose cost was NaN or infinite, discarded (over all iterations).
    pub discarded: usize,
    /// Lowest and weighted mean cost of the last iteration's samples.
    pub best_cost: f64,
    pub mean_cost: f64,
    /// Wall time of the step and the part spent in the task cost (the model), seconds.
    pub seconds: f64,
    pub task_seconds: f64,
    /// Whether particle 1 rolled out a guide ([`Mppi::set_guide`], [`Mppi::step_guided`]).
    pub guided: bool,
}

/// The controller: its configuration, fixed noise, and the warm-started mean.
pub struct Mppi {
    config: MppiConfig,
    costs: CostConfig,
    dof: usize,
    dts: Vec<f64>,
    /// Time left in the horizon after each step.
    remaining: Vec<f64>,
    /// The noise's Halton points and spline basis, and its last draw (`particles ×
    /// horizon × dof`, unit variance), redrawn every update.
    sampler: HaltonKnots,
    noise: Vec<f64>,
    /// Updates since the last reset (seeds the noise).
    updates: u64,
    /// Noise standard deviation per joint.
    sigma: Vec<f64>,
    acceleration_limits: Vec<f64>,
    /// `horizon × dof` mean accelerations.
    mean: Vec<f64>,
    /// Which horizon steps evaluate the task, and the collision terms.
    task_steps: Vec<bool>,
    check_steps: Vec<bool>,
    /// An acceleration sequence the next step samples in place of one noise sample
    /// ([`Mppi::set_guide`]).
    guide: Option<Vec<f64>>,
}

/// One rollout's output: its summed state costs and the gripper poses at task steps.
struct Rollout {
    cost: f64,
    poses: Vec<Pose>,
}

impl Mppi {
    /// A controller for `robot` whose joints accelerate at most `acceleration_limits`.
    pub fn new(
        robot: &Robot,
        acceleration_limits: &[f64],
        config: MppiConfig,
        costs: CostConfig,
    ) -> Result<Mppi> {
        config.validate()?;
        costs.validate()?;
        let dof = robot.dof();
        if acceleration_limits.len() != dof
            || acceleration_limits
                .iter()
                .any(|a| !(a.is_finite() && *a > 0.0))
        {
            return Err(Error::Config(format!(
                "{} acceleration limits given for {} joints; each must be finite and positive",
                acceleration_limits.len(),
                dof
            )));
        }
        let h = config.horizon;
        let dts = config.step_lengths();
        let remaining = (0..h).map(|t| dts[t + 1..].iter().sum()).collect();
        let noise = Vec::new();
        let sigma = vec![config.covariance.sqrt(); dof];
        let every = |k: usize| (0..h).map(|t| (t + 1) % k == 0 || t == h - 1).collect();
        Ok(Mppi {
            dof,
            dts,
            remaining,
            sampler: HaltonKnots::new(config.particles, h, dof, config.knots),
            noise,
            updates: 0,
            sigma,
            acceleration_limits: acceleration_limits.to_vec(),
            mean: vec![0.0; h * dof],
            task_steps: every(costs.task_every),
            check_steps: every(costs.collision_every),
            guide: None,
            config,
            costs,
        })
    }

    pub fn config(&self) -> &MppiConfig {
        &self.config
    }

    pub fn costs(&self) -> &CostConfig {
        &self.costs
    }

    /// Forgets the warm start and any [`Mppi::set_covariance`] (a new episode).
    pub fn reset(&mut self) {
        self.mean.iter_mut().for_each(|v| *v = 0.0);
        self.updates = 0;
        self.guide = None;
        self.sigma.fill(self.config.covariance.sqrt());
    }

    /// The noise variance from now until the next [`Mppi::reset`], in place of
    /// `config.covariance` (a phase of an episode that needs finer control).
    pub fn set_covariance(&mut self, covariance: f64) -> Result<()> {
        if !crate::valid_covariance(covariance) {
            return Err(Error::Config(format!(
                "an MPPI noise variance of {covariance} must be in (0, 100]"
            )));
        }
        self.sigma.fill(covariance.sqrt());
        Ok(())
    }

    /// An acceleration sequence (`horizon × dof`, clamped to the limits) that the next
    /// [`Mppi::step`] rolls out and weighs in place of one noise sample in each of its
    /// updates — a plan from outside the sampling (a descent of the task cost's
    /// gradient), which the weighting takes only where it costs less.
    pub fn set_guide(&mut self, guide: Vec<f64>) -> Result<()> {
        if guide.len() != self.config.horizon * self.dof || guide.iter().any(|v| !v.is_finite()) {
            return Err(Error::Config(format!(
                "an MPPI guide must hold horizon x dof = {} finite accelerations, not {}",
                self.config.horizon * self.dof,
                guide.len()
            )));
        }
        self.guide = Some(guide);
        Ok(())
    }

    /// The planned mean accelerations, `horizon × dof`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Warm start: the mean moved one control period (`dt`) along in time. The steps
    /// are not all `dt` long, so each new step takes the old mean at its start time
    /// plus `dt` (the last step's value past the end).
    fn shift(&mut self) {
        let (h, dof) = (self.config.horizon, self.dof);
        let old = self.mean.clone();
        let mut start = 0.0;
        let mut s = 0;
        let mut old_start = 0.0;
        for t in 0..h {
            let when = start + self.config.dt;
            while s + 1 < h && old_start + self.dts[s] <= when + 1e-12 {
                old_start += self.dts[s];
                s += 1;
            }
            self.mean[t * dof..(t + 1) * dof].copy_from_slice(&old[s * dof..(s + 1) * dof]);
            start += self.dts[t];
        }
    }

    /// Task-cost poses per rollout: the horizon steps where `[cost] task_every` puts the
    /// task cost, and the last.
    pub fn task_count(&self) -> usize {
        self.task_steps.iter().filter(|&&b| b).count()
    }

    /// The acceleration sequence of particle `i` (the mean for 0, the guide if one is set
    /// for 1, zero for the last `zero_fraction`, else mean + noise), clamped to the
    /// limits, into `u`.
    fn particle(&self, i: usize, u: &mut [f64]) {
        let (h, dof) = (self.config.horizon, self.dof);
        let zeros = (self.config.particles as f64 * self.config.zero_fraction).round() as usize;
        if i >= self.config.particles - zeros {
            u.iter_mut().for_each(|v| *v = 0.0);
            return;
        }
        if let (1, Some(guide)) = (i, &self.guide) {
            for (k, (v, g)) in u.iter_mut().zip(guide).enumerate() {
                let a = self.acceleration_limits[k % dof];
                *v = g.clamp(-a, a);
            }
            return;
        }
        for (k, v) in u.iter_mut().enumerate() {
            let j = k % dof;
            let e = if i == 0 {
                0.0
            } else {
                self.noise[i * h * dof + k] * self.sigma[j]
            };
            let a = self.acceleration_limits[j];
            *v = (self.mean[k] + e).clamp(-a, a);
        }
    }

    fn rollout(
        &self,
        world: &World,
        state: &State,
        u: &[f64],
        spheres: &mut WorldSpheres,
    ) -> Rollout {
        let dof = self.dof;
        let mut q = state.q.clone();
        let mut qd = state.qd.clone();
        let mut cost = 0.0;
        let mut discount = 1.0;
        let mut poses = Vec::with_capacity(self.task_count());
        for t in 0..self.config.horizon {
            let dt = self.dts[t];
            for j in 0..dof {
                qd[j] += u[t * dof + j] * dt;
                q[j] += qd[j] * dt;
            }
            let mut c = state_cost(
                world.robot,
                &self.acceleration_limits,
                &self.costs,
                &q,
                &qd,
                self.remaining[t],
            );
            if self.check_steps[t] {
                let (k, gripper) = configuration_cost(world, &self.costs, &q, spheres);
                c += k;
                if self.task_steps[t] {
                    poses.push(gripper);
                }
            } else if self.task_steps[t] {
                poses.push(world.robot.tcp(&q) * Gripper::tcp().inverse());
            }
            cost += discount * c;
            discount *= self.config.gamma;
        }
        Rollout { cost, poses }
    }

    /// One control step from `state`: `iterations` updates of the mean, then the first
    /// acceleration, and the mean shifted by one step for the next call.
    pub fn step(&mut self, world: &World, task: &dyn TaskCost, state: &State) -> StepReport {
        self.step_planned(world, task, state, None::<fn(&Mppi) -> Vec<f64>>)
    }

    /// [`Mppi::step`] with this step's guide ([`Mppi::set_guide`]) made by `plan`, which
    /// runs beside the rollouts of the other particles of the first update: a guide is one
    /// sequential pass, so made before the step it would leave all but one core idle. The
    /// guide's own rollout follows theirs; the answer is that of `set_guide(plan(self))`
    /// and then `step`. A plan that is not a valid guide is left out
    /// ([`StepReport::guided`] false) and particle 1 samples the noise.
    pub fn step_guided(
        &mut self,
        world: &World,
        task: &dyn TaskCost,
        state: &State,
        plan: impl FnOnce(&Mppi) -> Vec<f64> + Send,
    ) -> StepReport {
        self.step_planned(world, task, state, Some(plan))
    }

    fn step_planned(
        &mut self,
        world: &World,
        task: &dyn TaskCost,
        state: &State,
        mut plan: Option<impl FnOnce(&Mppi) -> Vec<f64> + Send>,
    ) -> StepReport {
        let started = Instant::now();
        let (n, h, dof) = (self.config.particles, self.config.horizon, self.dof);
        let task_discounts: Vec<f64> = (0..h)
            .filter(|&t| self.task_steps[t])
            .map(|t| self.config.gamma.powi(t as i32))
            .collect();
        // How far ahead each particle's task poses lie: the end of their steps.
        let times: Vec<f64> = (0..h)
            .filter(|&t| self.task_steps[t])
            .map(|t| self.dts[..=t].iter().sum::<f64>())
            .collect::<Vec<_>>()
            .repeat(n);
        let mut discarded = 0;
        let mut task_seconds = 0.0;
        let mut guided = self.guide.is_some();
        let (mut best_cost, mut mean_cost) = (f64::NAN, f64::NAN);
        for _ in 0..self.config.iterations {
            // A fresh scramble of the Halton sequence each update: a fixed sample set
            // (STORM's default) can hold no sequence that brakes a drifting arm.
            let seed = nmf_core::seed::mix(self.config.seed ^ nmf_core::seed::mix(self.updates));
            self.sampler.draw(seed, &mut self.noise);
            self.updates += 1;
            let this = &*self;
            let sample = |this: &Mppi, spheres: &mut WorldSpheres, i: usize| {
                let mut u = vec![0.0; h * dof];
                this.particle(i, &mut u);
                let r = this.rollout(world, state, &u, spheres);
                (u, r)
            };
            let samples: Vec<(Vec<f64>, Rollout)> = match plan.take() {
                Some(plan) => {
                    // Particle 1 (the guide's) waits for the plan; the rest run beside it.
                    let (guide, mut samples) = rayon::join(
                        || plan(this),
                        || {
                            (0..n)
                                .into_par_iter()
                                .map_init(WorldSpheres::default, |spheres, i| {
                                    (i != 1).then(|| sample(this, spheres, i))
                                })
                                .collect::<Vec<_>>()
                        },
                    );
                    guided = self.set_guide(guide).is_ok();
                    samples[1] = Some(sample(self, &mut WorldSpheres::default(), 1));
                    samples.into_iter().flatten().collect()
                }
                _ => (0..n)
                    .into_par_iter()
                    .map_init(WorldSpheres::default, |spheres, i| sample(this, spheres, i))
                    .collect(),
            };
            let poses: Vec<Pose> = samples
                .iter()
                .flat_map(|(_, r)| r.poses.iter().copied())
                .collect();
            let mut task_costs = vec![0.0; poses.len()];
            let t0 = Instant::now();
            if self.costs.task > 0.0 {
                task.evaluate(&poses, &times, &mut task_costs);
            }
            task_seconds += t0.elapsed().as_secs_f64();
            let per = task_discounts.len();
            let costs: Vec<f64> = samples
                .iter()
                .enumerate()
                .map(|(i, (_, r))| {
                    let task: f64 = task_costs[i * per..(i + 1) * per]
                        .iter()
                        .zip(&task_discounts)
                        .map(|(c, d)| c * d)
                        .sum();
                    r.cost + self.costs.task * task
                })
                .collect();
            let finite = costs.iter().filter(|c| c.is_finite());
            let min = finite.clone().copied().fold(f64::INFINITY, f64::min);
            discarded += costs.iter().filter(|c| !c.is_finite()).count();
            if !min.is_finite() {
                // Every sample is unusable: keep the mean as it is.
                continue;
            }
            let weights: Vec<f64> = costs
                .iter()
                .map(|&c| {
                    if c.is_finite() {
                        (-(c - min) / self.config.temperature).exp()
                    } else {
                        0.0
                    }
                })
                .collect();
            let total: f64 = weights.iter().sum();
            let mut update = vec![0.0; h * dof];
            for ((u, _), w) in samples.iter().zip(&weights) {
                let w = w / total;
                for (a, b) in update.iter_mut().zip(u) {
                    *a += w * b;
                }
            }
            let alpha = self.config.step_size;
            for (m, a) in self.mean.iter_mut().zip(&update) {
                *m = (1.0 - alpha) * *m + alpha * a;
            }
            best_cost = min;
            mean_cost = costs
                .iter()
                .zip(&weights)
                .filter(|(c, _)| c.is_finite())
                .map(|(c, w)| c * w / total)
                .sum();
        }
        self.guide = None;
        let action: Vec<f64> = self.mean[..dof]
            .iter()
            .zip(&self.acceleration_limits)
            .map(|(v, a)| v.clamp(-a, *a))
            .collect();
        self.shift();
        StepReport {
            action,
            discarded,
            best_cost,
            mean_cost,
            seconds: started.elapsed().as_secs_f64(),
            task_seconds,
            guided,
        }
    }
}

//! Grasp trials (the paper's grasp-success table): the object at a random place and yaw
//! on the table; a grasp pose from the learned cost (sampling-based optimisation over
//! SE(3)) or, for the oracle, the best ground-truth grasp; pose-reaching MPC from the
//! robot's home through a pre-grasp to it; then the physics trial at the pose the arm
//! actually reached.

use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use nmf_core::se3::{random_rotation, rotation_angle};
use nmf_core::{Gripper, Pose};
use nmf_model::Embedded;
use nmf_mpc::{GraspCost, Mppi, PoseReaching, State, TaskCost, World};
use nmf_robot::WorldSpheres;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::physics::{Approach, ArmSphere, Outcome, PhysicsConfig, PhysicsObject, TrialResult};
use crate::reach::uniform;
use crate::{Bench, Error, Result};

/// How grasp trials choose, reach and test a grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspTrialConfig {
    /// Cross-entropy search over SE(3) on the learned grasp cost: poses per iteration,
    /// iterations, and the elite count the next distribution is fitted to.
    pub samples: usize,
    pub iterations: usize,
    pub elites: usize,
    /// The first iteration draws TCP positions within this distance (m) of the object's
    /// centre and orientations uniformly.
    pub search_radius: f64,
    /// The pre-grasp: the grasp backed off this far (m) along its approach axis; the arm
    /// reaches it first (within 1 cm and 10°, or for at most half of `reach_seconds`),
    /// then the grasp.
    pub pregrasp: f64,
    /// Simulated time the arm gets to reach the grasp (s), and the errors at which it
    /// counts as there (the trial starts then, or at the time limit).
    pub reach_seconds: f64,
    pub settle_translation: f64,
    pub settle_rotation_deg: f64,
    /// Robustness: the physics trial also runs this many times with the whole approach
    /// moved rigidly so the grasp pose shifts by `perturb_translation` (m, a random
    /// direction) and turns by `perturb_rotation_deg` (a random axis through the TCP); the
    /// record says how many of them hold.
    pub perturbations: usize,
    pub perturb_translation: f64,
    pub perturb_rotation_deg: f64,
}

impl Default for GraspTrialConfig {
    fn default() -> Self {
        GraspTrialConfig {
            samples: 500,
            iterations: 8,
            elites: 25,
            search_radius: 0.2,
            pregrasp: 0.08,
            reach_seconds: 30.0,
            settle_translation: 0.003,
            settle_rotation_deg: 3.0,
            perturbations: 6,
            perturb_translation: 0.003,
            perturb_rotation_deg: 3.0,
        }
    }
}

impl GraspTrialConfig {
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(m));
        if self.samples < 2 || self.samples > 1_000_000 {
            return bad(format!(
                "trial.samples = {} is out of 2 ..= 1000000",
                self.samples
            ));
        }
        if self.iterations == 0 || self.iterations > 1000 {
            return bad(format!(
                "trial.iterations = {} is out of 1 ..= 1000",
                self.iterations
            ));
        }
        if self.elites < 2 || self.elites > self.samples {
            return bad(format!(
                "trial.elites = {} must be in 2 ..= trial.samples ({})",
                self.elites, self.samples
            ));
        }
        for (name, v, hi) in [
            ("search_radius", self.search_radius, 2.0),
            ("pregrasp", self.pregrasp, 1.0),
            ("reach_seconds", self.reach_seconds, 600.0),
            ("settle_translation", self.settle_translation, 1.0),
            ("settle_rotation_deg", self.settle_rotation_deg, 180.0),
            ("perturb_translation", self.perturb_translation, 0.1),
            ("perturb_rotation_deg", self.perturb_rotation_deg, 90.0),
        ] {
            if !(v.is_finite() && v >= 0.0 && v <= hi) {
                return bad(format!("trial.{name} = {v} must be in [0, {hi}]"));
            }
        }
        if self.perturbations > 100 {
            return bad(format!(
                "trial.perturbations = {} is out of 0 ..= 100",
                self.perturbations
            ));
        }
        if self.search_radius == 0.0 || self.reach_seconds == 0.0 {
            return bad("trial.search_radius and trial.reach_seconds must be positive".into());
        }
        Ok(())
    }
}

/// Where the grasp pose comes from.
pub enum GraspSource<'a> {
    /// Minimising the learned grasp cost of this embedded object over SE(3).
    Learned(&'a Embedded),
    /// The ground-truth grasp of the highest score the arm can reach.
    Oracle,
}

/// One grasp trial's record.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspTrial {
    pub index: usize,
    /// The object's world pose.
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub object_pose: Pose,
    /// The chosen grasp (gripper frame, world) and its cost (learned: C = V̂ + w_c·[p̂ ≥
    /// τ]; oracle: the grasp's antipodal score).
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub target: Pose,
    pub target_cost: f64,
    /// The chosen pose's errors to the closest ground-truth grasp (TCP distance, m;
    /// rotation, degrees): how good the learned optimum is.
    pub target_translation_error: f64,
    pub target_rotation_error_deg: f64,
    /// Reaching: simulated seconds used, when the arm turned from the pre-grasp to the
    /// grasp, whether the settle thresholds were met, the pose reached (gripper frame,
    /// world) and its errors to the target.
    pub reach_seconds: f64,
    pub pregrasp_seconds: Option<f64>,
    pub settled: bool,
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub reached: Pose,
    pub reach_translation_error: f64,
    pub reach_rotation_error_deg: f64,
    /// The physics trial: the object resting where it was placed, the hand and the arm
    /// following the reach from home in physics, then closing at the reached pose.
    pub physics: TrialResult,
    /// The same trial with the reach moved so the reached pose is perturbed, and how many
    /// of those held.
    pub perturbations: Vec<Perturbation>,
    pub perturbations_held: usize,
}

/// One perturbed re-run of a trial's physics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Perturbation {
    /// The shift of the reached TCP (m) and the turn about it (a unit axis, degrees), both
    /// in the hand's frame at the reached pose.
    pub translation: [f64; 3],
    pub rotation_axis: [f64; 3],
    pub rotation_deg: f64,
    pub outcome: Outcome,
}

/// A reach from home: its joint positions at every control step (home first), the time
/// step, when it turned to the grasp, and whether it settled there.
struct Reach {
    path: Vec<Vec<f64>>,
    dt: f64,
    pregrasp_seconds: Option<f64>,
    settled: bool,
}

/// Arm spheres that pass this close (m) to the object's surface during a reach join the
/// physics as kinematic balls; the rest cannot touch it.
const ARM_MARGIN: f64 = 0.03;

/// The parallel-jaw hand is symmetric under a half turn about its approach axis: of a
/// grasp and its half-turned twin, the one closer in orientation to `hand`.
fn toward(grasp: &Pose, hand: &Pose) -> Pose {
    let twin = grasp * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    if rotation_angle(&twin.rotation, &hand.rotation)
        < rotation_angle(&grasp.rotation, &hand.rotation)
    {
        twin
    } else {
        *grasp
    }
}

/// Errors between two gripper poses' TCPs: (translation m, rotation degrees).
fn tcp_errors(a: &Pose, b: &Pose) -> (f64, f64) {
    let (a, b) = (a * Gripper::tcp(), b * Gripper::tcp());
    (
        (a.translation.vector - b.translation.vector).norm(),
        rotation_angle(&a.rotation, &b.rotation).to_degrees(),
    )
}

impl Bench {
    /// Draws trial `index`'s object pose: a random place (the reach area) and yaw.
    fn draw_placement(&self, area: &crate::ReachConfig, rng: &mut ChaCha8Rng) -> Pose {
        let x = uniform(rng, area.place_x);
        let y = uniform(rng, area.place_y);
        let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        Translation3::new(x, y, 0.0)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * self.rest
    }

    /// An IK solution within the limits for the gripper pose, free of the collisions the
    /// controller's model sees (arm spheres — the gripper's included — vs the table, the
    /// arm's vs the object, self-collision): a pose the MPC can settle at.
    fn reachable(&self, gripper: &Pose, object_pose: &Pose) -> bool {
        self.reachable_skipping(gripper, object_pose, self.gripper_link)
    }

    /// [`Bench::reachable`], with the spheres of `skip_link` left out of the object
    /// check (none: the hand's count too, as on the way to a pre-grasp).
    fn reachable_skipping(
        &self,
        gripper: &Pose,
        object_pose: &Pose,
        skip_link: Option<usize>,
    ) -> bool {
        let r = self
            .robot
            .ik(&(gripper * Gripper::tcp()), self.robot.home(), &self.ik);
        if !r.success || !self.robot.within_limits(&r.q) {
            return false;
        }
        let mut spheres = nmf_robot::WorldSpheres::default();
        self.robot.world_spheres(&r.q, &mut spheres);
        !(self.robot.self_collides(&spheres)
            || self
                .robot
                .hits_table(&spheres, nmf_core::TABLE_HEIGHT, None)
            || self
                .robot
                .hits_object(&spheres, object_pose, &self.grid, skip_link))
    }

    /// The learned grasp pose: cross-entropy search on C = V̂ + w_c·[p̂ ≥ τ] (poses
    /// whose hand reaches into the table excluded); the best pose seen, and its cost.
    fn search_grasp(
        &self,
        field: &Embedded,
        object_pose: &Pose,
        mpc: &Mppi,
        config: &GraspTrialConfig,
        rng: &mut ChaCha8Rng,
    ) -> (Pose, f64) {
        let task = GraspCost {
            field,
            object_pose: *object_pose,
            velocity: Vector3::zeros(),
            collision_weight: mpc.costs().grasp_collision,
            threshold: mpc.costs().grasp_threshold,
        };
        let checker = &self.checker;
        let centre = object_pose.translation.vector;
        let normal = |rng: &mut ChaCha8Rng| {
            // Box–Muller: one standard normal.
            let u: f64 = rng.random_range(f64::EPSILON..1.0);
            let v: f64 = rng.random_range(0.0..1.0);
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let mut mean_t = Vector3::zeros();
        let mut std_t = Vector3::repeat(config.search_radius / 2.0);
        let mut mean_r = UnitQuaternion::identity();
        let mut std_r = 0.0;
        let mut best = (Pose::identity(), f64::INFINITY);
        let mut costs = vec![0.0; config.samples];
        for iteration in 0..config.iterations {
            // TCP poses (world); the cost takes gripper poses.
            let tcps: Vec<Pose> = (0..config.samples)
                .map(|_| {
                    if iteration == 0 {
                        // Uniform in the ball and over orientations.
                        let dir = random_rotation(rng) * Vector3::x();
                        let r = config.search_radius * rng.random_range(0.0f64..1.0).cbrt();
                        Pose::from_parts(Translation3::from(centre + dir * r), random_rotation(rng))
                    } else {
                        let t = mean_t
                            + Vector3::new(
                                std_t.x * normal(rng),
                                std_t.y * normal(rng),
                                std_t.z * normal(rng),
                            );
                        let w = Vector3::new(normal(rng), normal(rng), normal(rng)) * std_r;
                        Pose::from_parts(
                            Translation3::from(centre + t),
                            UnitQuaternion::from_scaled_axis(w) * mean_r,
                        )
                    }
                })
                .collect();
            let grippers: Vec<Pose> = tcps.iter().map(|t| t * Gripper::tcp().inverse()).collect();
            task.evaluate(&grippers, &vec![0.0; grippers.len()], &mut costs);
            for (c, g) in costs.iter_mut().zip(&grippers) {
                if !c.is_finite() || checker.hits_table_fast(g) {
                    *c = f64::INFINITY;
                }
            }
            let mut order: Vec<usize> = (0..config.samples).collect();
            order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
            // Elites: the cheapest poses the arm can settle at (checked lazily, cheapest
            // first, at most four times the elite count: IK is the costly part).
            let chosen: Vec<usize> = order
                .iter()
                .take(4 * config.elites)
                .copied()
                .filter(|&i| costs[i].is_finite() && self.reachable(&grippers[i], object_pose))
                .take(config.elites)
                .collect();
            if let Some(&i) = chosen.first()
                && costs[i] < best.1
            {
                best = (grippers[i], costs[i]);
            }
            let elites: Vec<&Pose> = chosen.iter().map(|&i| &tcps[i]).collect();
            if elites.len() < 2 {
                continue;
            }
            let n = elites.len() as f64;
            mean_t = elites
                .iter()
                .map(|p| p.translation.vector - centre)
                .sum::<Vector3<f64>>()
                / n;
            let var = elites
                .iter()
                .map(|p| (p.translation.vector - centre - mean_t).map(|v| v * v))
                .sum::<Vector3<f64>>()
                / n;
            std_t = var.map(|v| v.sqrt().max(1e-3));
            // Mean rotation: the normalised sum of the elites' quaternions, each on the
            // best one's hemisphere.
            let q0 = elites[0].rotation.into_inner();
            let sum = elites
                .iter()
                .map(|p| {
                    let q = p.rotation.into_inner();
                    if q.dot(&q0) < 0.0 { -q } else { q }
                })
                .fold(nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0), |a, b| a + b);
            mean_r = UnitQuaternion::from_quaternion(sum);
            let spread = elites
                .iter()
                .map(|p| rotation_angle(&p.rotation, &mean_r).powi(2))
                .sum::<f64>()
                / n;
            // Per-axis standard deviation of an isotropic rotation spread.
            std_r = (spread / 3.0).sqrt().max(0.01);
        }
        // The learned V̂ is flat (≈ 0) over a basin around each goal, so the best single
        // sample is anywhere in it; the final distribution's mean — the elites' centre —
        // is the better estimate of the goal, unless it costs more.
        let mean = Pose::from_parts(Translation3::from(centre + mean_t), mean_r)
            * Gripper::tcp().inverse();
        let mut c = [0.0];
        task.evaluate(std::slice::from_ref(&mean), &[0.0], &mut c);
        if c[0].is_finite()
            && !checker.hits_table_fast(&mean)
            && c[0] <= best.1 + 0.005
            && self.reachable(&mean, object_pose)
        {
            (mean, c[0])
        } else {
            best
        }
    }

    /// The oracle's grasp: of the ground-truth grasps the arm can settle at (the
    /// pre-grasp too, with the hand clear of the object) and that hold in physics when the hand comes straight in from the
    /// pre-grasp (as `nmf grasps --physics` tests them: the ground truth is the set of
    /// grasps that work, as ACRONYM's are), one of the highest score (within 0.02 of the
    /// best), the one the hand at home turns least to; and its score.
    fn oracle_grasp(
        &self,
        object_pose: &Pose,
        pregrasp: f64,
        physics_object: &PhysicsObject,
        physics: &PhysicsConfig,
    ) -> Option<(Pose, f64)> {
        let home = self.home_gripper();
        let mut order: Vec<usize> = (0..self.grasps.len()).collect();
        order.sort_by(|&a, &b| self.grasp_scores[b].total_cmp(&self.grasp_scores[a]));
        let mut best: Option<(Pose, f64, f64)> = None;
        for i in order {
            let score = self.grasp_scores[i];
            if best.as_ref().is_some_and(|b| score < b.1 - 0.02) {
                break;
            }
            let g = toward(&(object_pose * self.grasps[i]), &home);
            let turn = rotation_angle(&g.rotation, &home.rotation);
            if best.as_ref().is_some_and(|b| turn >= b.2) {
                continue;
            }
            let pre = g * Translation3::new(0.0, 0.0, -pregrasp);
            // Physics last: it costs a hundred IK solves.
            if self.reachable(&g, object_pose)
                && self.reachable_skipping(&pre, object_pose, None)
                && self.holds(i, pregrasp, physics_object, physics)
            {
                best = Some((g, score, turn));
            }
        }
        best.map(|(g, score, _)| (g, score))
    }

    /// Whether grasp `i` holds in physics with the object at rest and the hand straight in
    /// from `pregrasp` back; found once and kept.
    fn holds(
        &self,
        i: usize,
        pregrasp: f64,
        physics_object: &PhysicsObject,
        physics: &PhysicsConfig,
    ) -> bool {
        let mut cache = self.holds.lock().unwrap_or_else(|e| e.into_inner());
        let key = (pregrasp, physics.clone());
        if cache.key.as_ref() != Some(&key) {
            cache.key = Some(key);
            cache.verdicts = vec![None; self.grasps.len()];
        }
        *cache.verdicts[i].get_or_insert_with(|| {
            let g = self.rest * self.grasps[i];
            physics_object
                .trial(
                    &Approach::straight(&g, pregrasp, physics.approach_speed),
                    &self.rest,
                    physics,
                )
                .success
        })
    }

    /// The gripper's pose at the robot's home configuration.
    fn home_gripper(&self) -> Pose {
        self.robot.tcp(self.robot.home()) * Gripper::tcp().inverse()
    }

    /// Drives the arm from home to the pre-grasp, then to `target`, with pose-reaching
    /// MPPI, until it settles at `target` or the time is up.
    fn reach_grasp(
        &self,
        mpc: &mut Mppi,
        target: &Pose,
        object_pose: &Pose,
        config: &GraspTrialConfig,
    ) -> Reach {
        let dt = mpc.config().dt;
        mpc.reset();
        let mut state = State {
            q: self.robot.home().to_vec(),
            qd: vec![0.0; self.robot.dof()],
        };
        // Until the pre-grasp the hand's spheres count against the object like the arm's,
        // so the reach goes around it; from there on the hand must come close, and only
        // the arm's count.
        let clear_of_object = World {
            robot: &self.robot,
            object: Some((&self.grid, *object_pose)),
            gripper_link: None,
        };
        let into_grasp = World {
            gripper_link: self.gripper_link,
            ..clear_of_object
        };
        let pre = target * Translation3::new(0.0, 0.0, -config.pregrasp);
        let mut goal = if config.pregrasp > 0.0 { pre } else { *target };
        let mut pregrasp_seconds = (config.pregrasp == 0.0).then_some(0.0);
        let steps = (config.reach_seconds / dt).ceil() as usize;
        let mut path = vec![state.q.clone()];
        let gripper = |q: &[f64]| self.robot.tcp(q) * Gripper::tcp().inverse();
        for step in 0..steps {
            let task = PoseReaching {
                goals: vec![goal],
                velocity: Vector3::zeros(),
                rotation_weight: mpc.costs().reach_rotation,
            };
            let world = if goal == *target {
                &into_grasp
            } else {
                &clear_of_object
            };
            let report = mpc.step(world, &task as &dyn TaskCost, &state);
            self.integrate(&mut state, &report.action, dt);
            path.push(state.q.clone());
            let now = gripper(&state.q);
            let (t, r) = tcp_errors(&now, &goal);
            if step % 100 == 0 {
                log::debug!(
                    "reach step {step}: {} {t:.4} m {r:.1} deg, best cost {:.3}",
                    if goal == *target {
                        "grasp"
                    } else {
                        "pre-grasp"
                    },
                    report.best_cost
                );
            }
            if goal != *target {
                // On to the grasp once near the pre-grasp, or when half the time is gone
                // (a plan stalled short of the pre-grasp's orientation may still make it).
                if (t <= 0.01 && r <= 10.0) || 2 * step >= steps {
                    goal = *target;
                    pregrasp_seconds = Some((step + 1) as f64 * dt);
                }
            } else if t <= config.settle_translation && r <= config.settle_rotation_deg {
                return Reach {
                    path,
                    dt,
                    pregrasp_seconds,
                    settled: true,
                };
            }
        }
        Reach {
            path,
            dt,
            pregrasp_seconds,
            settled: false,
        }
    }

    /// A reach as the approach of a physics trial: the hand at every control step, and
    /// the arm's spheres that come within [`ARM_MARGIN`] of the object on the way (the
    /// gripper's own spheres left out: the hand's boxes stand for them).
    fn approach(&self, reach: &Reach, object_pose: &Pose) -> Result<Approach> {
        let mut spheres = WorldSpheres::default();
        let centres: Vec<Vec<Point3<f64>>> = reach
            .path
            .iter()
            .map(|q| {
                self.robot.world_spheres(q, &mut spheres);
                spheres.centers.clone()
            })
            .collect();
        let model = self.robot.spheres();
        let skip = self.gripper_link.map_or(0..0, |l| model.range(l));
        let to_object = object_pose.inverse();
        let arm = (0..model.len())
            .filter(|i| !skip.contains(i))
            .filter(|&i| {
                centres.iter().any(|c| {
                    !self
                        .grid
                        .is_clear(&(to_object * c[i]), model.radius(i) + ARM_MARGIN)
                })
            })
            .map(|i| ArmSphere {
                radius: model.radius(i),
                centres: centres.iter().map(|c| c[i]).collect(),
            })
            .collect();
        let times = (0..reach.path.len()).map(|k| k as f64 * reach.dt).collect();
        let hand = reach
            .path
            .iter()
            .map(|q| self.robot.tcp(q) * Gripper::tcp().inverse())
            .collect();
        Approach::new(times, hand, arm)
    }

    /// Runs grasp trial `index` (its own seeded stream): the object placed in `area`'s
    /// ranges, the grasp from `source`, the reach by `mpc`, the `physics` trial.
    #[allow(clippy::too_many_arguments)]
    pub fn grasp_trial(
        &self,
        physics_object: &PhysicsObject,
        source: &GraspSource,
        mpc: &mut Mppi,
        config: &GraspTrialConfig,
        area: &crate::ReachConfig,
        physics: &PhysicsConfig,
        seed: u64,
        index: usize,
    ) -> Result<GraspTrial> {
        let mut rng = ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(
            seed ^ nmf_core::seed::mix(0x6772_6173_7000 + index as u64),
        ));
        let object_pose = self.draw_placement(area, &mut rng);
        let (target, target_cost) = match source {
            GraspSource::Learned(field) => {
                let (g, cost) = self.search_grasp(field, &object_pose, mpc, config, &mut rng);
                (toward(&g, &self.home_gripper()), cost)
            }
            GraspSource::Oracle => self
                .oracle_grasp(&object_pose, config.pregrasp, physics_object, physics)
                .ok_or_else(|| {
                    Error::Episode(format!(
                        "trial {index}: the arm reaches none of the {} grasps that hold in physics",
                        self.grasps.len()
                    ))
                })?,
        };
        // The closest ground-truth grasp, either twin of it.
        let truth = self
            .grasps
            .iter()
            .map(|g| toward(&(object_pose * g), &target))
            .min_by(|a, b| {
                nmf_core::step_length(&target, a).total_cmp(&nmf_core::step_length(&target, b))
            })
            .expect("a bench has grasps");
        let (tt, tr) = tcp_errors(&target, &truth);
        let reach = self.reach_grasp(mpc, &target, &object_pose, config);
        let approach = self.approach(&reach, &object_pose)?;
        let reached = *approach.grasp();
        let (rt, rr) = tcp_errors(&reached, &target);
        // The perturbations draw from their own stream: their count leaves the trial's
        // placement, search and reach as they are.
        let mut prng = ChaCha8Rng::seed_from_u64(nmf_core::seed::mix(
            seed ^ nmf_core::seed::mix(0x7065_7274_0000 + index as u64),
        ));
        let tcp = reached * Gripper::tcp();
        let deltas: Vec<(Vector3<f64>, Vector3<f64>)> = (0..config.perturbations)
            .map(|_| {
                (
                    random_rotation(&mut prng) * Vector3::x() * config.perturb_translation,
                    random_rotation(&mut prng) * Vector3::x(),
                )
            })
            .collect();
        let mut runs = vec![approach.clone()];
        for (t, axis) in &deltas {
            let turn = UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(*axis),
                config.perturb_rotation_deg.to_radians(),
            );
            let delta = tcp * Pose::from_parts(Translation3::from(*t), turn) * tcp.inverse();
            runs.push(approach.moved(&delta));
        }
        let mut results: Vec<TrialResult> = runs
            .par_iter()
            .map(|a| physics_object.trial(a, &object_pose, physics))
            .collect();
        let physics = results.remove(0);
        let perturbations: Vec<Perturbation> = deltas
            .iter()
            .zip(&results)
            .map(|((t, axis), r)| Perturbation {
                translation: [t.x, t.y, t.z],
                rotation_axis: [axis.x, axis.y, axis.z],
                rotation_deg: config.perturb_rotation_deg,
                outcome: r.outcome,
            })
            .collect();
        Ok(GraspTrial {
            index,
            object_pose,
            target,
            target_cost,
            target_translation_error: tt,
            target_rotation_error_deg: tr,
            reach_seconds: (reach.path.len() - 1) as f64 * reach.dt,
            pregrasp_seconds: reach.pregrasp_seconds,
            settled: reach.settled,
            reached,
            reach_translation_error: rt,
            reach_rotation_error_deg: rr,
            perturbations_held: results.iter().filter(|r| r.success).count(),
            physics,
            perturbations,
        })
    }
}

/// A run's success counts, with the 95 % interval of the rate, and how its trials ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GraspSummary {
    pub trials: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Wilson score interval of the success rate at 95 %.
    pub success_interval: [f64; 2],
    /// Trials by outcome (held, knocked, missed, dropped, slipped).
    pub held: usize,
    pub knocked: usize,
    pub missed: usize,
    pub dropped: usize,
    pub slipped: usize,
    /// Knocked trials whose object was carried up and held all the same.
    pub held_after_knock: usize,
    /// Held at the reached pose and at every perturbation of it.
    pub robust: usize,
    /// Perturbed runs that held, over all perturbed runs.
    pub perturbations_held: usize,
    pub perturbations: usize,
    /// Reaches that settled within the thresholds; reached poses where the open hand
    /// intersects the object as placed.
    pub settled: usize,
    pub grasp_collisions: usize,
}

pub fn summarise_grasps(trials: &[GraspTrial]) -> GraspSummary {
    let count = |f: &dyn Fn(&GraspTrial) -> bool| trials.iter().filter(|t| f(t)).count();
    let outcome = |o: Outcome| count(&|t| t.physics.outcome == o);
    let successes = count(&|t| t.physics.success);
    GraspSummary {
        trials: trials.len(),
        successes,
        success_rate: successes as f64 / trials.len().max(1) as f64,
        success_interval: crate::summary::wilson_interval(successes, trials.len()),
        held: outcome(Outcome::Held),
        knocked: outcome(Outcome::Knocked),
        missed: outcome(Outcome::Missed),
        dropped: outcome(Outcome::Dropped),
        slipped: outcome(Outcome::Slipped),
        held_after_knock: count(&|t| t.physics.carried && t.physics.knocked),
        robust: count(&|t| t.physics.success && t.perturbations_held == t.perturbations.len()),
        perturbations_held: trials.iter().map(|t| t.perturbations_held).sum(),
        perturbations: trials.iter().map(|t| t.perturbations.len()).sum(),
        settled: count(&|t| t.settled),
        grasp_collisions: count(&|t| t.physics.grasp_collision),
    }
}

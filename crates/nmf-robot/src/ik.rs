//! Inverse kinematics by damped least squares with joint-limit clamping and seeded random
//! restarts.

use nalgebra::{Matrix6, Matrix6xX, Vector6};
use nmf_core::Pose;
use nmf_core::check::{self, OutOfRange};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::Robot;

/// Settings of [`Robot::ik`].
#[derive(Clone, Debug, PartialEq)]
pub struct IkOptions {
    /// Largest accepted TCP position error (m).
    pub position_tolerance: f64,
    /// Largest accepted TCP rotation error (rad).
    pub rotation_tolerance: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Damping λ of (J Jᵀ + λ² I)⁻¹.
    pub damping: f64,
    /// Largest joint change per iteration (rad or m).
    pub max_step: f64,
    /// Attempts from random configurations after the seeded one fails.
    pub restarts: usize,
    /// Seed of the random restarts.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            position_tolerance: 1e-3,
            rotation_tolerance: 0.5f64.to_radians(),
            max_iterations: 150,
            damping: 0.02,
            max_step: 0.3,
            restarts: 20,
            seed: 0,
        }
    }
}

impl IkOptions {
    /// Checks every value's range; keys as the configuration file writes them.
    pub fn validate(&self) -> Result<(), OutOfRange> {
        check::real(
            "ik.position_tolerance",
            self.position_tolerance,
            |v| v > 0.0 && v <= 0.1,
            "(0, 0.1]",
        )?;
        check::holds(
            self.rotation_tolerance.is_finite()
                && self.rotation_tolerance > 0.0
                && self.rotation_tolerance.to_degrees() <= 45.0 + 1e-9,
            "ik.rotation_tolerance_deg",
            self.rotation_tolerance.to_degrees(),
            "(0, 45]",
        )?;
        check::real(
            "ik.damping",
            self.damping,
            |v| (0.0..=10.0).contains(&v),
            "0 ..= 10",
        )?;
        check::real(
            "ik.max_step",
            self.max_step,
            |v| v > 0.0 && v <= 10.0,
            "(0, 10]",
        )?;
        check::count("ik.max_iterations", self.max_iterations, 1, 100_000)?;
        check::count("ik.restarts", self.restarts, 0, 10_000)
    }
}

/// The outcome of [`Robot::ik`]: on failure, `q` is the best configuration found.
#[derive(Clone, Debug, PartialEq)]
pub struct IkResult {
    pub success: bool,
    pub q: Vec<f64>,
    /// TCP position error (m) and rotation error (rad) of `q`.
    pub position_error: f64,
    pub rotation_error: f64,
    /// Iterations over all attempts.
    pub iterations: usize,
}

impl Robot {
    /// A configuration within the joint limits whose TCP reaches `target` (world frame)
    /// within the tolerances, starting from `seed_q` and then, if that fails, from
    /// random configurations (seeded by `options.seed`, so the result is reproducible).
    /// Starting from a nearby solution gives a nearby solution.
    pub fn ik(&self, target: &Pose, seed_q: &[f64], options: &IkOptions) -> IkResult {
        let mut q = seed_q.to_vec();
        self.clamp(&mut q);
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        let mut best: Option<IkResult> = None;
        let mut iterations = 0;
        for attempt in 0..=options.restarts {
            if attempt > 0 {
                q = self.random_configuration(&mut rng);
            }
            let r = self.dls(target, q.clone(), options);
            iterations += r.iterations;
            let better = best.as_ref().is_none_or(|b| {
                r.position_error + r.rotation_error * 0.1
                    < b.position_error + b.rotation_error * 0.1
            });
            let done = r.success;
            if better || done {
                best = Some(r);
            }
            if done {
                break;
            }
        }
        let mut best = best.expect("at least one attempt");
        best.iterations = iterations;
        best
    }

    /// A configuration uniform within the joint limits (±π for unlimited joints).
    pub fn random_configuration(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| {
                let lo = if j.lower.is_finite() {
                    j.lower
                } else {
                    -std::f64::consts::PI
                };
                let hi = if j.upper.is_finite() {
                    j.upper
                } else {
                    std::f64::consts::PI
                };
                rng.random_range(lo..=hi)
            })
            .collect()
    }

    fn dls(&self, target: &Pose, mut q: Vec<f64>, o: &IkOptions) -> IkResult {
        let result = |q: Vec<f64>, e: &Vector6<f64>, iterations, success| IkResult {
            success,
            position_error: e.fixed_rows::<3>(0).norm(),
            rotation_error: e.fixed_rows::<3>(3).norm(),
            q,
            iterations,
        };
        let converged = |e: &Vector6<f64>| {
            e.fixed_rows::<3>(0).norm() <= o.position_tolerance
                && e.fixed_rows::<3>(3).norm() <= o.rotation_tolerance
        };
        // The joint frames' buffer is reused across the iterations.
        let mut frames = Vec::with_capacity(self.dof());
        for it in 0..o.max_iterations {
            // One pass of FK gives both the error and the Jacobian.
            self.joint_frames_into(&q, &mut frames);
            let tcp = self.tcp_at(&frames);
            let e = pose_error(target, &tcp);
            if converged(&e) {
                return result(q, &e, it, true);
            }
            let j = self.jacobian_at(&frames, &tcp);
            let jt = j.transpose();
            let jjt = gram(&j) + Matrix6::identity() * (o.damping * o.damping);
            let Some(y) = jjt.lu().solve(&e) else { break };
            let mut dq = &jt * y;
            let largest = dq.amax();
            if largest > o.max_step {
                dq *= o.max_step / largest;
            }
            for (v, d) in q.iter_mut().zip(dq.iter()) {
                *v += d;
            }
            self.clamp(&mut q);
        }
        let e = pose_error(target, &self.tcp(&q));
        let success = converged(&e);
        result(q, &e, o.max_iterations, success)
    }
}

/// J Jᵀ for the 6 × n Jacobian, each entry a fused multiply-add chain over the joints in
/// order from zero: the bits of nalgebra's product, which for more than 5 joints goes
/// through matrixmultiply's FMA kernel on a CPU with FMA, without that path's packing
/// buffers and dispatch, which cost more than the 6 × 6 × n products themselves.
fn gram(j: &Matrix6xX<f64>) -> Matrix6<f64> {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    if has_fma() {
        // SAFETY: the CPU has FMA, checked just above.
        return unsafe { gram_fma(j) };
    }
    gram_chain(j)
}

/// Whether this x86 CPU has FMA (cached by the standard library after the first ask).
#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
fn has_fma() -> bool {
    std::is_x86_feature_detected!("fma")
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "fma")]
unsafe fn gram_fma(j: &Matrix6xX<f64>) -> Matrix6<f64> {
    gram_chain(j)
}

/// `mul_add` is correctly rounded everywhere: the FMA instruction where the caller
/// enables it, the C library's `fma` otherwise; the same bits either way.
#[inline(always)]
fn gram_chain(j: &Matrix6xX<f64>) -> Matrix6<f64> {
    let mut out = Matrix6::zeros();
    for r in 0..6 {
        for c in 0..6 {
            let mut acc = 0.0;
            for k in 0..j.ncols() {
                acc = j[(r, k)].mul_add(j[(c, k)], acc);
            }
            out[(r, c)] = acc;
        }
    }
    out
}

/// TCP error towards `target`: translation, then the rotation vector (axis · angle)
/// taking the current orientation to the target's, both in the world frame.
fn pose_error(target: &Pose, tcp: &Pose) -> Vector6<f64> {
    let dp = target.translation.vector - tcp.translation.vector;
    let dr = (target.rotation * tcp.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// For more than 5 joints on a CPU with FMA (nalgebra then runs matrixmultiply's FMA
        /// kernel) the Gram matrix is nalgebra's product to the bit, so IK's answers stay
        /// the same.
        #[test]
        fn the_gram_matrix_is_nalgebras_product_to_the_bit(
            n in 6usize..10,
            values in proptest::collection::vec(-2.0..2.0f64, 60),
        ) {
            let j = Matrix6xX::from_iterator(n, values.into_iter().take(6 * n));
            let expected = &j * j.transpose();
            let got = gram(&j);
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            if has_fma() {
                prop_assert_eq!(got.map(f64::to_bits), expected.map(f64::to_bits));
                return Ok(());
            }
            prop_assert!((got - expected).amax() < 1e-12);
        }
    }
}

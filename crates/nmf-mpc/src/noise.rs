//! The exploration noise of MPPI (STORM's "halton-knot" samples): a scrambled Halton
//! sequence over (joint, knot) made Gaussian, each joint's knots smoothed into a cubic
//! B-spline over the horizon. Drawn once, as STORM does with fixed samples, so a control
//! step costs no sampling.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The first `n` primes (Halton bases).
fn primes(n: usize) -> Vec<u64> {
    let mut out = Vec::with_capacity(n);
    let mut c = 2u64;
    while out.len() < n {
        if out.iter().all(|p| !c.is_multiple_of(*p)) {
            out.push(c);
        }
        c += 1;
    }
    out
}

/// Van der Corput radical inverse of `i` in `base`.
fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// A cubic uniform B-spline with control points `knots` (end points repeated so the
/// curve starts and ends near them), sampled at `n` evenly spaced parameters.
fn bspline(knots: &[f64], n: usize) -> Vec<f64> {
    let m = knots.len();
    let c = |i: isize| knots[i.clamp(0, m as isize - 1) as usize];
    (0..n)
        .map(|s| {
            // Segments between control points -1 ..= m: parameter u in [0, m - 1].
            let u = if n == 1 {
                0.0
            } else {
                s as f64 * (m - 1) as f64 / (n - 1) as f64
            };
            let seg = (u.floor() as isize).min(m as isize - 2).max(0);
            let t = u - seg as f64;
            let (t2, t3) = (t * t, t * t * t);
            let b0 = (1.0 - t).powi(3) / 6.0;
            let b1 = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0;
            let b2 = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
            let b3 = t3 / 6.0;
            b0 * c(seg - 1) + b1 * c(seg) + b2 * c(seg + 1) + b3 * c(seg + 2)
        })
        .collect()
}

/// `samples × horizon × dof` unit-variance noise (per joint over all samples and steps),
/// sample-major then step then joint.
pub(crate) fn halton_knot_noise(
    samples: usize,
    horizon: usize,
    dof: usize,
    knots: usize,
    seed: u64,
) -> Vec<f64> {
    let dims = dof * knots;
    let bases = primes(dims + dims % 2);
    // Cranley–Patterson rotation: a seeded shift of every dimension, modulo 1.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shift: Vec<f64> = bases.iter().map(|_| rng.random_range(0.0..1.0)).collect();
    let mut out = vec![0.0; samples * horizon * dof];
    for s in 0..samples {
        // Skip the sequence's first points (all near 0 in every base).
        let index = s as u64 + 20;
        let u: Vec<f64> = bases
            .iter()
            .zip(&shift)
            .map(|(&b, &d)| {
                let v = (radical_inverse(index, b) + d).fract();
                v.clamp(1e-12, 1.0 - 1e-12)
            })
            .collect();
        // Box–Muller on pairs of dimensions: uniform → standard normal.
        let mut z = Vec::with_capacity(u.len());
        for pair in u.chunks(2) {
            let r = (-2.0 * pair[0].ln()).sqrt();
            let a = std::f64::consts::TAU * pair[1];
            z.push(r * a.cos());
            z.push(r * a.sin());
        }
        for j in 0..dof {
            let curve = bspline(&z[j * knots..(j + 1) * knots], horizon);
            for (t, v) in curve.into_iter().enumerate() {
                out[(s * horizon + t) * dof + j] = v;
            }
        }
    }
    // Smoothing shrinks the variance; give each joint unit variance again.
    for j in 0..dof {
        let values = (0..samples * horizon).map(|k| out[k * dof + j]);
        let (sum, sq) = values.fold((0.0, 0.0), |(a, b), v| (a + v, b + v * v));
        let count = (samples * horizon) as f64;
        let var = sq / count - (sum / count).powi(2);
        let scale = if var > 1e-12 { 1.0 / var.sqrt() } else { 1.0 };
        let mean = sum / count;
        for k in 0..samples * horizon {
            out[k * dof + j] = (out[k * dof + j] - mean) * scale;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halton_points_fill_the_unit_interval_evenly() {
        let mut v: Vec<f64> = (1..64).map(|i| radical_inverse(i, 2)).collect();
        v.sort_by(f64::total_cmp);
        // Base 2: the points 1 ..= 63 are exactly the multiples of 1/64.
        for (k, x) in v.iter().enumerate() {
            assert!((x - (k + 1) as f64 / 64.0).abs() < 1e-12);
        }
        assert_eq!(primes(6), vec![2, 3, 5, 7, 11, 13]);
    }

    #[test]
    fn noise_is_smooth_unit_variance_and_deterministic() {
        let a = halton_knot_noise(64, 30, 7, 5, 3);
        assert_eq!(a, halton_knot_noise(64, 30, 7, 5, 3));
        assert_ne!(a, halton_knot_noise(64, 30, 7, 5, 4));
        let var: f64 = (0..64 * 30).map(|k| a[k * 7].powi(2)).sum::<f64>() / (64.0 * 30.0);
        assert!((var - 1.0).abs() < 1e-9, "{var}");
        // Steps of a B-spline curve are small against its spread.
        let mut step = 0.0;
        for s in 0..64 {
            for t in 1..30 {
                step += (a[(s * 30 + t) * 7] - a[(s * 30 + t - 1) * 7]).abs();
            }
        }
        step /= 64.0 * 29.0;
        assert!(step < 0.35, "mean step {step}");
    }

    #[test]
    fn bspline_of_constant_knots_is_constant() {
        for v in bspline(&[2.0; 5], 30) {
            assert!((v - 2.0).abs() < 1e-12);
        }
    }
}

//! The exploration noise of MPPI (STORM's "halton-knot" samples): a scrambled Halton
//! sequence over (joint, knot) made Gaussian, each joint's knots smoothed into a cubic
//! B-spline over the horizon. STORM keeps one fixed sample set; here every update
//! scrambles the sequence afresh, so the points and the basis are computed once and a draw
//! only shifts, transforms and blends them.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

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

/// The cubic uniform B-spline over `m` control points (end points repeated so the curve
/// starts and ends near them) at `n` evenly spaced parameters: per parameter, the four
/// control points it blends and their weights.
fn bspline_basis(m: usize, n: usize) -> Vec<([usize; 4], [f64; 4])> {
    let c = |i: isize| i.clamp(0, m as isize - 1) as usize;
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
            let weights = [
                (1.0 - t).powi(3) / 6.0,
                (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
                (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
                t3 / 6.0,
            ];
            ([c(seg - 1), c(seg), c(seg + 1), c(seg + 2)], weights)
        })
        .collect()
}

/// The curve of [`bspline_basis`] through `knots` at one parameter.
fn blend(knots: &[f64], (index, weight): &([usize; 4], [f64; 4])) -> f64 {
    weight[0] * knots[index[0]]
        + weight[1] * knots[index[1]]
        + weight[2] * knots[index[2]]
        + weight[3] * knots[index[3]]
}

/// The noise for one shape: `samples × horizon × dof`, `knots` per joint.
pub(crate) struct HaltonKnots {
    samples: usize,
    horizon: usize,
    dof: usize,
    knots: usize,
    dims: usize,
    /// `samples × dims` radical inverses (`dims` = joints × knots, rounded up to even
    /// for Box–Muller's pairs).
    points: Vec<f64>,
    basis: Vec<([usize; 4], [f64; 4])>,
}

impl HaltonKnots {
    pub(crate) fn new(samples: usize, horizon: usize, dof: usize, knots: usize) -> HaltonKnots {
        let dims = dof * knots;
        let bases = primes(dims + dims % 2);
        // Skip the sequence's first points (all near 0 in every base).
        let points = (0..samples as u64)
            .flat_map(|s| bases.iter().map(move |&b| radical_inverse(s + 20, b)))
            .collect();
        HaltonKnots {
            samples,
            horizon,
            dof,
            knots,
            dims: bases.len(),
            points,
            basis: bspline_basis(knots, horizon),
        }
    }

    /// `samples × horizon × dof` unit-variance noise (per joint over all samples and
    /// steps), sample-major then step then joint, into `out`; `seed` picks the scramble.
    pub(crate) fn draw(&self, seed: u64, out: &mut Vec<f64>) {
        let (horizon, dof, knots, dims) = (self.horizon, self.dof, self.knots, self.dims);
        // Cranley–Patterson rotation: a seeded shift of every dimension, modulo 1.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let shift: Vec<f64> = (0..dims).map(|_| rng.random_range(0.0..1.0)).collect();
        out.resize(self.samples * horizon * dof, 0.0);
        out.par_chunks_mut(horizon * dof)
            .zip(self.points.par_chunks(dims))
            .for_each_init(
                || Vec::with_capacity(dims),
                |z, (sample, points)| {
                    // Box–Muller on pairs of dimensions: uniform → standard normal.
                    z.clear();
                    let uniform =
                        |k: usize| (points[k] + shift[k]).fract().clamp(1e-12, 1.0 - 1e-12);
                    for k in (0..dims).step_by(2) {
                        let r = (-2.0 * uniform(k).ln()).sqrt();
                        let a = std::f64::consts::TAU * uniform(k + 1);
                        z.push(r * a.cos());
                        z.push(r * a.sin());
                    }
                    for j in 0..dof {
                        let curve = &z[j * knots..(j + 1) * knots];
                        for (t, b) in self.basis.iter().enumerate() {
                            sample[t * dof + j] = blend(curve, b);
                        }
                    }
                },
            );
        // Smoothing shrinks the variance; give each joint unit variance again.
        let (mut sum, mut sq) = (vec![0.0; dof], vec![0.0; dof]);
        for row in out.chunks_exact(dof) {
            for (j, &v) in row.iter().enumerate() {
                sum[j] += v;
                sq[j] += v * v;
            }
        }
        let count = (self.samples * horizon) as f64;
        let (mean, scale): (Vec<f64>, Vec<f64>) = sum
            .iter()
            .zip(&sq)
            .map(|(&sum, &sq)| {
                let var = sq / count - (sum / count).powi(2);
                let scale = if var > 1e-12 { 1.0 / var.sqrt() } else { 1.0 };
                (sum / count, scale)
            })
            .unzip();
        out.par_chunks_mut(dof).for_each(|row| {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (*v - mean[j]) * scale[j];
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(samples: usize, horizon: usize, dof: usize, knots: usize, seed: u64) -> Vec<f64> {
        let mut out = Vec::new();
        HaltonKnots::new(samples, horizon, dof, knots).draw(seed, &mut out);
        out
    }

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
        let a = noise(64, 30, 7, 5, 3);
        assert_eq!(a, noise(64, 30, 7, 5, 3));
        let mut reused = noise(64, 30, 7, 5, 4);
        assert_ne!(a, reused);
        // A draw into the last one's buffer (as the controller does) equals a fresh one.
        HaltonKnots::new(64, 30, 7, 5).draw(3, &mut reused);
        assert_eq!(a, reused);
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
        for b in bspline_basis(5, 30) {
            assert!((blend(&[2.0; 5], &b) - 2.0).abs() < 1e-12);
        }
    }
}

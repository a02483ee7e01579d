//! `sin` and `cos` of several angles at once, written so the compiler vectorises the
//! lane loops (no calls, no branches): the batched FK's trigonometry. Cody–Waite
//! reduction by π/2 and the minimax polynomials of Cephes (Moshier) on [−π/4, π/4];
//! accurate to a few ulp, checked against the standard library in the tests. Kept because
//! `benches/kinematics.rs` shows the batched FK faster with it than with `f64::sin_cos`.

// The lane kernels index several arrays by the lane in lock-step; that is the shape the
// vectoriser wants, so clippy's iterator suggestion is declined here.
#![allow(clippy::needless_range_loop)]

/// 1.5 · 2⁵²: adding it rounds to an integer held in the low mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// π/2 split so that n · PIO2_HI is exact for the small n of joint angles.
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
const PIO2_LO: f64 = 6.077_100_506_506_192e-11;

const S: [f64; 6] = [
    1.589_623_015_765_465_7e-10,
    -2.505_074_776_285_780_7e-8,
    2.755_731_362_138_572_5e-6,
    -1.984_126_982_958_954e-4,
    8.333_333_333_322_118e-3,
    -1.666_666_666_666_663e-1,
];
const C: [f64; 6] = [
    -1.135_853_652_138_768_2e-11,
    2.087_570_084_197_473e-9,
    -2.755_731_417_929_674e-7,
    2.480_158_728_885_170_5e-5,
    -1.388_888_888_887_305_6e-3,
    4.166_666_666_666_659_3e-2,
];

/// `(sin x, cos x)` for every lane; valid for |x| < 2³⁰ (joint angles are far smaller).
#[inline(always)]
pub(crate) fn sin_cos_lanes<const L: usize>(x: &[f64; L]) -> ([f64; L], [f64; L]) {
    let mut sin = [0.0; L];
    let mut cos = [0.0; L];
    for l in 0..L {
        let y = x[l] * std::f64::consts::FRAC_2_PI + ROUND;
        let quadrant = y.to_bits() & 3;
        let n = y - ROUND;
        let r = (x[l] - n * PIO2_HI) - n * PIO2_LO;
        let z = r * r;
        let ps = ((((S[0] * z + S[1]) * z + S[2]) * z + S[3]) * z + S[4]) * z + S[5];
        let pc = ((((C[0] * z + C[1]) * z + C[2]) * z + C[3]) * z + C[4]) * z + C[5];
        let s = r + r * z * ps;
        let c = 1.0 - 0.5 * z + z * z * pc;
        // Quadrant q: sin x = (s, c, −s, −c)[q], cos x = (c, −s, −c, s)[q]; selected and
        // negated with bit masks, which is exact and branch-free.
        let swap = (quadrant & 1).wrapping_neg();
        let (sb, cb) = (s.to_bits(), c.to_bits());
        let a = (sb & !swap) | (cb & swap);
        let b = (cb & !swap) | (sb & swap);
        sin[l] = f64::from_bits(a ^ ((quadrant & 2) << 62));
        cos[l] = f64::from_bits(b ^ (((quadrant + 1) & 2) << 62));
    }
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_standard_library() {
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for i in 0..n {
            let x = -12.0 + 24.0 * i as f64 / n as f64;
            let xs = [x, -x, x * 0.5, x * 1e-3];
            let (s, c) = sin_cos_lanes(&xs);
            for l in 0..4 {
                worst = worst
                    .max((s[l] - xs[l].sin()).abs())
                    .max((c[l] - xs[l].cos()).abs());
            }
        }
        assert!(worst < 4e-16, "{worst:e}");
        // Exact at zero and at the quadrant boundary π/2 (whose cosine is 6.1e-17, as
        // FRAC_PI_2 is not exactly π/2).
        let (s, c) = sin_cos_lanes(&[0.0, std::f64::consts::FRAC_PI_2, -std::f64::consts::PI]);
        assert_eq!((s[0], c[0]), (0.0, 1.0));
        assert_eq!(s[1], 1.0);
        assert!(
            (c[1] - std::f64::consts::FRAC_PI_2.cos()).abs() < 1e-20,
            "{}",
            c[1]
        );
        assert_eq!(c[2], -1.0);
    }
}

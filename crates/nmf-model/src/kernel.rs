//! The heads' dense layers on x86-64 with AVX-512, or AVX2 and FMA: `out = epilogue(b +
//! x·Wᵀ)` with the weights packed once per embedded cloud into panels of 16 outputs, so a
//! block of outputs (AVX2: 6 rows × 16 in twelve registers; AVX-512: 12 rows × 32 in
//! 24) stays in registers across the whole inner product, the bias preloaded and the
//! ReLU (or the backward pass's ReLU′ mask) applied before the block is stored. `gemm`
//! packs the weights again on every call and leaves the bias and the ReLU to separate
//! passes over memory; for the heads' small layers (≤ 512 rows, 128 wide) that is a
//! large share of the work (`cargo bench -p nmf-model --bench fields`). Other CPUs keep
//! the `gemm` path in `infer.rs`.

/// Outputs per panel, and rows per register block.
pub(crate) const NR: usize = 16;
const MR: usize = 6;
/// Rows per register block with AVX-512: 12 rows × 2 panels fill 24 of 32 registers.
const MR512: usize = 12;

/// A dense layer's weights `[n, k]` as panels of [`NR`] outputs, each `k × NR` values
/// (inner index the output), zero-padded to a whole panel; the bias padded alike.
pub(crate) struct Packed {
    panels: Vec<f32>,
    bias: Vec<f32>,
    k: usize,
}

/// What happens to a block of outputs before it is stored.
#[derive(Clone, Copy)]
pub(crate) enum Epilogue<'a> {
    None,
    Relu,
    /// Zero where the forward activation (`[rows × stride]`) is not positive: ReLU′.
    Mask(&'a [f32], usize),
}

impl Packed {
    /// `w` `[n, k]` row-major and its bias (`None`: zeros).
    pub fn new(w: &[f32], bias: Option<&[f32]>, n: usize, k: usize) -> Packed {
        let padded = n.div_ceil(NR) * NR;
        let mut panels = vec![0.0f32; padded * k];
        for o in 0..n {
            let (p, j) = (o / NR, o % NR);
            for kk in 0..k {
                panels[p * k * NR + kk * NR + j] = w[o * k + kk];
            }
        }
        let mut b = vec![0.0f32; padded];
        if let Some(bias) = bias {
            b[..n].copy_from_slice(bias);
        }
        Packed { panels, bias: b, k }
    }

    /// The output stride: the outputs padded to whole panels.
    pub fn stride(&self) -> usize {
        self.bias.len()
    }

    /// `out[r · stride + o] = epilogue(b[o] + Σ x[r · ldx + j] · w[o, j])` for `rows` rows
    /// (the padding outputs come out as zeros). `None`, with nothing written, when this
    /// CPU has neither AVX-512 nor AVX2 with FMA.
    pub fn forward(
        &self,
        rows: usize,
        x: &[f32],
        ldx: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) -> Option<()> {
        assert!(ldx >= self.k && (rows == 0 || x.len() >= (rows - 1) * ldx + self.k));
        assert!(out.len() >= rows * self.stride());
        if let Epilogue::Mask(m, ld) = epilogue {
            assert!(ld == self.stride() && m.len() >= rows * ld);
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the feature is present; the asserts above bound every access.
            unsafe { self.forward_avx512(rows, x, ldx, out, epilogue) };
            return Some(());
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the features are present; the asserts above bound every access.
            unsafe { self.forward_avx2(rows, x, ldx, out, epilogue) };
            return Some(());
        }
        let _ = (rows, x, ldx, out, epilogue);
        None
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn forward_avx512(
        &self,
        rows: usize,
        x: &[f32],
        ldx: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) {
        let ldo = self.stride();
        let panels = ldo / NR;
        let mut p = 0;
        while p < panels {
            // Two panels side by side where there are two: 12 rows × 32 outputs in 24
            // of the 32 registers.
            let two = panels - p >= 2;
            let width = if two { 2 } else { 1 };
            let panel = &self.panels[p * self.k * NR..(p + width) * self.k * NR];
            let bias = &self.bias[p * NR..(p + width) * NR];
            let mut r = 0;
            while r < rows {
                let m = (rows - r).min(MR512);
                let xs = &x[r * ldx..];
                let os = &mut out[r * ldo + p * NR..];
                let mask = match epilogue {
                    Epilogue::Mask(a, ld) => Some((&a[r * ld + p * NR..], ld)),
                    _ => None,
                };
                let relu = matches!(epilogue, Epilogue::Relu);
                let k = self.k;
                // SAFETY: m rows of x (stride ldx, k used), of out and of the mask
                // (stride ldo / ld, width · NR used from the panel's column) lie in the
                // slices.
                unsafe {
                    macro_rules! rows {
                        ($($m:literal)*) => {
                            match (m, two) {
                                $(($m, true) => block512::<$m, 2>(k, xs, ldx, panel, bias, os, ldo, relu, mask),)*
                                $(($m, false) => block512::<$m, 1>(k, xs, ldx, panel, bias, os, ldo, relu, mask),)*
                                _ => unreachable!(),
                            }
                        };
                    }
                    rows!(1 2 3 4 5 6 7 8 9 10 11 12)
                }
                r += m;
            }
            p += width;
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2(
        &self,
        rows: usize,
        x: &[f32],
        ldx: usize,
        out: &mut [f32],
        epilogue: Epilogue,
    ) {
        let ldo = self.stride();
        for p in 0..ldo / NR {
            let panel = &self.panels[p * self.k * NR..(p + 1) * self.k * NR];
            let bias = &self.bias[p * NR..(p + 1) * NR];
            let mut r = 0;
            while r < rows {
                let m = (rows - r).min(MR);
                let xs = &x[r * ldx..];
                let os = &mut out[r * ldo + p * NR..];
                let mask = match epilogue {
                    Epilogue::Mask(a, ld) => Some((&a[r * ld + p * NR..], ld)),
                    _ => None,
                };
                let relu = matches!(epilogue, Epilogue::Relu);
                // SAFETY: m rows of x (stride ldx, k used), of out and of the mask
                // (stride ldo / ld, NR used from the panel's column) lie in the slices.
                unsafe {
                    match m {
                        6 => block::<6>(self.k, xs, ldx, panel, bias, os, ldo, relu, mask),
                        5 => block::<5>(self.k, xs, ldx, panel, bias, os, ldo, relu, mask),
                        4 => block::<4>(self.k, xs, ldx, panel, bias, os, ldo, relu, mask),
                        3 => block::<3>(self.k, xs, ldx, panel, bias, os, ldo, relu, mask),
                        2 => block::<2>(self.k, xs, ldx, panel, bias, os, ldo, relu, mask),
                        _ => block::<1>(self.k, xs, ldx, panel, bias, os, ldo, relu, mask),
                    }
                }
                r += m;
            }
        }
    }
}

/// One block of `M` rows × [`NR`] outputs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn block<const M: usize>(
    k: usize,
    x: &[f32],
    ldx: usize,
    panel: &[f32],
    bias: &[f32],
    out: &mut [f32],
    ldo: usize,
    relu: bool,
    mask: Option<(&[f32], usize)>,
) {
    use std::arch::x86_64::*;
    debug_assert!(panel.len() >= k * NR && bias.len() >= NR);
    debug_assert!(x.len() >= (M - 1) * ldx + k && out.len() >= (M - 1) * ldo + NR);
    // SAFETY (whole body): the caller guarantees the lengths checked above.
    unsafe {
        let b0 = _mm256_loadu_ps(bias.as_ptr());
        let b1 = _mm256_loadu_ps(bias.as_ptr().add(8));
        let mut acc = [[b0, b1]; M];
        let (xp, wp) = (x.as_ptr(), panel.as_ptr());
        for j in 0..k {
            let w0 = _mm256_loadu_ps(wp.add(j * NR));
            let w1 = _mm256_loadu_ps(wp.add(j * NR + 8));
            for (r, a) in acc.iter_mut().enumerate() {
                let v = _mm256_broadcast_ss(&*xp.add(r * ldx + j));
                a[0] = _mm256_fmadd_ps(v, w0, a[0]);
                a[1] = _mm256_fmadd_ps(v, w1, a[1]);
            }
        }
        let zero = _mm256_setzero_ps();
        for (r, a) in acc.iter_mut().enumerate() {
            if relu {
                a[0] = _mm256_max_ps(a[0], zero);
                a[1] = _mm256_max_ps(a[1], zero);
            }
            if let Some((m, ld)) = mask {
                let m0 = _mm256_loadu_ps(m.as_ptr().add(r * ld));
                let m1 = _mm256_loadu_ps(m.as_ptr().add(r * ld + 8));
                a[0] = _mm256_and_ps(a[0], _mm256_cmp_ps::<_CMP_GT_OQ>(m0, zero));
                a[1] = _mm256_and_ps(a[1], _mm256_cmp_ps::<_CMP_GT_OQ>(m1, zero));
            }
            _mm256_storeu_ps(out.as_mut_ptr().add(r * ldo), a[0]);
            _mm256_storeu_ps(out.as_mut_ptr().add(r * ldo + 8), a[1]);
        }
    }
}

/// One block of `M` rows × `P` panels of [`NR`] outputs, one 16-wide register per
/// panel and row.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn block512<const M: usize, const P: usize>(
    k: usize,
    x: &[f32],
    ldx: usize,
    panels: &[f32],
    bias: &[f32],
    out: &mut [f32],
    ldo: usize,
    relu: bool,
    mask: Option<(&[f32], usize)>,
) {
    use std::arch::x86_64::*;
    debug_assert!(panels.len() >= P * k * NR && bias.len() >= P * NR);
    debug_assert!(x.len() >= (M - 1) * ldx + k && out.len() >= (M - 1) * ldo + P * NR);
    // SAFETY (whole body): the caller guarantees the lengths checked above.
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut b = [zero; P];
        for (q, b) in b.iter_mut().enumerate() {
            *b = _mm512_loadu_ps(bias.as_ptr().add(q * NR));
        }
        let mut acc = [b; M];
        let (xp, wp) = (x.as_ptr(), panels.as_ptr());
        let mut w = [zero; P];
        for j in 0..k {
            for (q, w) in w.iter_mut().enumerate() {
                *w = _mm512_loadu_ps(wp.add(q * k * NR + j * NR));
            }
            for (r, a) in acc.iter_mut().enumerate() {
                let v = _mm512_set1_ps(*xp.add(r * ldx + j));
                for (a, w) in a.iter_mut().zip(&w) {
                    *a = _mm512_fmadd_ps(v, *w, *a);
                }
            }
        }
        for (r, a) in acc.iter_mut().enumerate() {
            for (q, a) in a.iter_mut().enumerate() {
                if relu {
                    *a = _mm512_max_ps(*a, zero);
                }
                if let Some((m, ld)) = mask {
                    let mv = _mm512_loadu_ps(m.as_ptr().add(r * ld + q * NR));
                    *a = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(mv, zero), *a);
                }
                _mm512_storeu_ps(out.as_mut_ptr().add(r * ldo + q * NR), *a);
            }
        }
    }
}

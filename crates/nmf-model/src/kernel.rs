//! The heads' dense layers on x86-64 with AVX-512, or AVX2 and FMA: `out = epilogue(b +
//! x·Wᵀ)` with the weights packed once per embedded cloud into panels of 16 outputs, so a
//! block of outputs (AVX2: 6 rows × 16 in twelve registers; AVX-512: 12 rows × 32 in
//! 24) stays in registers across the whole inner product, the bias preloaded and the
//! ReLU (or the backward pass's ReLU′ mask) applied before the block is stored. `gemm`
//! packs the weights again on every call and leaves the bias and the ReLU to separate
//! passes over memory; for the heads' small layers (≤ 512 rows, 128 wide) that is a
//! large share of the work (`cargo bench -p nmf-model --bench fields`). Other CPUs keep
//! the `gemm` path in `infer.rs`.

/// Outputs per panel.
pub(crate) const NR: usize = 16;
/// Rows per register block: AVX2, 6 rows × 1 panel in 12 of 16 registers; AVX-512, 12
/// rows × 2 panels in 24 of 32.
#[cfg(target_arch = "x86_64")]
const MR: usize = 6;
#[cfg(target_arch = "x86_64")]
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
    /// Zero where the forward activation, laid out as the output, is not positive:
    /// ReLU′.
    Mask(&'a [f32]),
}

impl Epilogue<'_> {
    /// The epilogue as a pass of its own over `out`, for the `gemm` path.
    pub fn apply(self, out: &mut [f32]) {
        match self {
            Epilogue::None => {}
            Epilogue::Relu => out.iter_mut().for_each(|v| *v = v.max(0.0)),
            Epilogue::Mask(a) => {
                for (v, a) in out.iter_mut().zip(a) {
                    if *a <= 0.0 {
                        *v = 0.0;
                    }
                }
            }
        }
    }
}

/// One register block's operands: `m` rows × `width` panels, the slices starting at
/// its first row and panel.
#[cfg(target_arch = "x86_64")]
struct Tile<'a> {
    m: usize,
    width: usize,
    k: usize,
    x: &'a [f32],
    ldx: usize,
    panels: &'a [f32],
    bias: &'a [f32],
    out: &'a mut [f32],
    ldo: usize,
    relu: bool,
    mask: Option<&'a [f32]>,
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
        if let Epilogue::Mask(m) = epilogue {
            assert!(m.len() >= rows * self.stride());
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            self.tiles(rows, x, ldx, out, epilogue, MR512, 2, |t| {
                macro_rules! blocks {
                    ($($m:literal)*) => {
                        match (t.m, t.width) {
                            $(($m, 2) => block512::<$m, 2>(t),)*
                            $(($m, _) => block512::<$m, 1>(t),)*
                            _ => unreachable!(),
                        }
                    };
                }
                // SAFETY: the feature is present; `tiles` hands each block slices that
                // hold it.
                unsafe { blocks!(1 2 3 4 5 6 7 8 9 10 11 12) }
            });
            return Some(());
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            self.tiles(rows, x, ldx, out, epilogue, MR, 1, |t| {
                // SAFETY: as above.
                unsafe {
                    match t.m {
                        6 => block::<6>(t),
                        5 => block::<5>(t),
                        4 => block::<4>(t),
                        3 => block::<3>(t),
                        2 => block::<2>(t),
                        _ => block::<1>(t),
                    }
                }
            });
            return Some(());
        }
        let _ = (rows, x, ldx, out, epilogue);
        None
    }

    /// Walks the output in register blocks of up to `mr` rows × `max_width` panels and
    /// hands each to `f` with its operands. The asserts of [`Packed::forward`] make every
    /// block's slices hold its rows.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    fn tiles(
        &self,
        rows: usize,
        x: &[f32],
        ldx: usize,
        out: &mut [f32],
        epilogue: Epilogue,
        mr: usize,
        max_width: usize,
        mut f: impl FnMut(Tile),
    ) {
        let (ldo, k) = (self.stride(), self.k);
        let panels = ldo / NR;
        let mut p = 0;
        while p < panels {
            let width = (panels - p).min(max_width);
            let mut r = 0;
            while r < rows {
                let m = (rows - r).min(mr);
                f(Tile {
                    m,
                    width,
                    k,
                    x: &x[r * ldx..],
                    ldx,
                    panels: &self.panels[p * k * NR..(p + width) * k * NR],
                    bias: &self.bias[p * NR..(p + width) * NR],
                    out: &mut out[r * ldo + p * NR..],
                    ldo,
                    relu: matches!(epilogue, Epilogue::Relu),
                    mask: match epilogue {
                        Epilogue::Mask(a) => Some(&a[r * ldo + p * NR..]),
                        _ => None,
                    },
                });
                r += m;
            }
            p += width;
        }
    }
}

/// One block of `M` rows × [`NR`] outputs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block<const M: usize>(t: Tile) {
    let (k, ldx, ldo, panel, bias, out) = (t.k, t.ldx, t.ldo, t.panels, t.bias, t.out);
    use std::arch::x86_64::*;
    debug_assert!(panel.len() >= k * NR && bias.len() >= NR);
    debug_assert!(t.x.len() >= (M - 1) * ldx + k && out.len() >= (M - 1) * ldo + NR);
    // SAFETY (whole body): the caller guarantees the lengths checked above.
    unsafe {
        let b0 = _mm256_loadu_ps(bias.as_ptr());
        let b1 = _mm256_loadu_ps(bias.as_ptr().add(8));
        let mut acc = [[b0, b1]; M];
        let (xp, wp) = (t.x.as_ptr(), panel.as_ptr());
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
            if t.relu {
                a[0] = _mm256_max_ps(a[0], zero);
                a[1] = _mm256_max_ps(a[1], zero);
            }
            if let Some(m) = t.mask {
                let m0 = _mm256_loadu_ps(m.as_ptr().add(r * ldo));
                let m1 = _mm256_loadu_ps(m.as_ptr().add(r * ldo + 8));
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
unsafe fn block512<const M: usize, const P: usize>(t: Tile) {
    let (k, ldx, ldo, panels, bias, out) = (t.k, t.ldx, t.ldo, t.panels, t.bias, t.out);
    use std::arch::x86_64::*;
    debug_assert!(panels.len() >= P * k * NR && bias.len() >= P * NR);
    debug_assert!(t.x.len() >= (M - 1) * ldx + k && out.len() >= (M - 1) * ldo + P * NR);
    // SAFETY (whole body): the caller guarantees the lengths checked above.
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut b = [zero; P];
        for (q, b) in b.iter_mut().enumerate() {
            *b = _mm512_loadu_ps(bias.as_ptr().add(q * NR));
        }
        let mut acc = [b; M];
        let (xp, wp) = (t.x.as_ptr(), panels.as_ptr());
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
                if t.relu {
                    *a = _mm512_max_ps(*a, zero);
                }
                if let Some(m) = t.mask {
                    let mv = _mm512_loadu_ps(m.as_ptr().add(r * ldo + q * NR));
                    *a = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(mv, zero), *a);
                }
                _mm512_storeu_ps(out.as_mut_ptr().add(r * ldo + q * NR), *a);
            }
        }
    }
}

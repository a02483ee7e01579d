//! The heads' dense layers on x86-64 with AVX-512, or AVX2 and FMA: `out = epilogue(b +
//! x·Wᵀ)` with the weights packed once per embedded cloud into panels of 16 outputs, so a
//! block of outputs (AVX2: 6 rows × 16 in twelve registers; AVX-512: 12 rows × 32 in
//! 24) stays in registers across the whole inner product, the bias preloaded and the
//! ReLU (or the backward pass's ReLU′ mask) applied before the block is stored. `gemm`
//! packs the weights again on every call and leaves the bias and the ReLU to separate
//! passes over memory; for the heads' small layers (≤ 512 rows, 128 wide) that is a
//! large share of the work (`cargo bench -p nmf-model --bench fields`). Other CPUs keep
//! the `gemm` path in `infer.rs`.
//!
//! With AVX-512 BF16 the hidden layers can also run in bfloat16 ([`PackedBf16`]): weights
//! and inputs rounded to bfloat16 (to nearest, ties to even), their products summed in
//! float32 by `vdpbf16ps`, which does twice the multiply-adds of an f32 FMA per
//! instruction. A layer whose next layer reads bfloat16 stores its outputs so
//! ([`Out::Bf16`]), as pairs of inputs in one 32-bit word, the low half first.

/// Runs a tile through the `M × P` instance of an AVX-512 block kernel (`M` ≤ 12 rows,
/// `P` ≤ 2 panels).
#[cfg(target_arch = "x86_64")]
macro_rules! blocks512 {
    ($kernel:ident, $t:ident) => {
        blocks512!(@ $kernel, $t, 1 2 3 4 5 6 7 8 9 10 11 12)
    };
    (@ $kernel:ident, $t:ident, $($m:literal)*) => {
        match ($t.m, $t.width) {
            $(($m, 2) => $kernel::<$m, 2>($t),)*
            $(($m, _) => $kernel::<$m, 1>($t),)*
            _ => unreachable!(),
        }
    };
}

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

/// Where a layer's outputs go: float32 (`ldo` apart), or rounded to bfloat16 pairs for
/// a next layer that reads them (`ldo / 2` words apart).
pub(crate) enum Out<'a> {
    F32(&'a mut [f32]),
    Bf16(&'a mut [u32]),
}

impl Out<'_> {
    /// The outputs from float `offset` on (a whole panel's start in the bfloat16 case).
    #[cfg(target_arch = "x86_64")]
    fn from(&mut self, offset: usize) -> Out<'_> {
        match self {
            Out::F32(o) => Out::F32(&mut o[offset..]),
            Out::Bf16(o) => Out::Bf16(&mut o[offset / 2..]),
        }
    }

    /// Room for `n` floats.
    fn holds(&self, n: usize) -> bool {
        match self {
            Out::F32(o) => o.len() >= n,
            Out::Bf16(o) => 2 * o.len() >= n,
        }
    }
}

/// One register block's operands: `m` rows × `width` panels, the slices starting at
/// its first row and panel; `T` is f32, or a pair of bfloat16 (and `k` counts pairs).
#[cfg(target_arch = "x86_64")]
struct Tile<'a, T> {
    m: usize,
    width: usize,
    k: usize,
    x: &'a [T],
    ldx: usize,
    panels: &'a [T],
    bias: &'a [f32],
    out: Out<'a>,
    ldo: usize,
    relu: bool,
    mask: Option<&'a [f32]>,
}

#[cfg(target_arch = "x86_64")]
impl<T> Tile<'_, T> {
    /// An `M × P` AVX-512 block's accumulators, the bias loaded; in debug builds, first
    /// checks that the slices hold the block.
    #[inline(always)]
    unsafe fn start512<const M: usize, const P: usize>(
        &self,
    ) -> [[std::arch::x86_64::__m512; P]; M] {
        debug_assert!(self.panels.len() >= P * self.k * NR && self.bias.len() >= P * NR);
        debug_assert!(self.x.len() >= (M - 1) * self.ldx + self.k);
        debug_assert!(self.out.holds((M - 1) * self.ldo + P * NR));
        // SAFETY: `bias` holds `P` panels (checked above in debug builds, by the caller's
        // slicing always).
        unsafe {
            let mut b = [std::arch::x86_64::_mm512_setzero_ps(); P];
            for (q, b) in b.iter_mut().enumerate() {
                *b = std::arch::x86_64::_mm512_loadu_ps(self.bias.as_ptr().add(q * NR));
            }
            [b; M]
        }
    }
}

/// Walks the output in register blocks of up to `mr` rows × `max_width` panels (each
/// `k` values of `T` deep) and hands each to `f` with its operands. The asserts of the
/// callers make every block's slices hold its rows.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
fn tiles<T>(
    (panels, bias, k): (&[T], &[f32], usize),
    rows: usize,
    (x, ldx): (&[T], usize),
    out: &mut Out,
    epilogue: Epilogue,
    (mr, max_width): (usize, usize),
    mut f: impl FnMut(Tile<T>),
) {
    let ldo = bias.len();
    let count = ldo / NR;
    let mut p = 0;
    while p < count {
        let width = (count - p).min(max_width);
        let mut r = 0;
        while r < rows {
            let m = (rows - r).min(mr);
            f(Tile {
                m,
                width,
                k,
                x: &x[r * ldx..],
                ldx,
                panels: &panels[p * k * NR..(p + width) * k * NR],
                bias: &bias[p * NR..(p + width) * NR],
                out: out.from(r * ldo + p * NR),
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

/// Whether this CPU runs [`PackedBf16`] and [`Out::Bf16`].
pub(crate) fn has_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// `x` rounded to bfloat16, to nearest, ties to even (as `vcvtneps2bf16`).
fn bf16_bits(x: f32) -> u32 {
    u32::from(half::bf16::from_f32(x).to_bits())
}

/// A dense layer's weights `[n, k]` rounded to bfloat16, as panels of [`NR`] outputs,
/// each `⌈k/2⌉ × NR` words: inputs `2j` (low half) and `2j + 1` of one output in word `j`,
/// zero-padded to whole pairs and panels; the bias in float32.
pub(crate) struct PackedBf16 {
    panels: Vec<u32>,
    bias: Vec<f32>,
    pairs: usize,
}

impl PackedBf16 {
    /// `w` `[n, k]` row-major and its bias.
    pub fn new(w: &[f32], bias: &[f32], n: usize, k: usize) -> PackedBf16 {
        let pairs = k.div_ceil(2);
        let padded = n.div_ceil(NR) * NR;
        let mut panels = vec![0u32; padded * pairs];
        let at = |o: usize, i: usize| if i < k { bf16_bits(w[o * k + i]) } else { 0 };
        for o in 0..n {
            let (p, j) = (o / NR, o % NR);
            for q in 0..pairs {
                panels[p * pairs * NR + q * NR + j] = at(o, 2 * q) | at(o, 2 * q + 1) << 16;
            }
        }
        let mut b = vec![0.0f32; padded];
        b[..n].copy_from_slice(bias);
        PackedBf16 {
            panels,
            bias: b,
            pairs,
        }
    }

    /// As [`Packed::forward`], from inputs stored as bfloat16 pairs (`ldx` words apart);
    /// `None`, with nothing written, when this CPU lacks AVX-512 BF16.
    pub fn forward(
        &self,
        rows: usize,
        x: &[u32],
        ldx: usize,
        mut out: Out,
        epilogue: Epilogue,
    ) -> Option<()> {
        let ldo = self.bias.len();
        assert!(ldx >= self.pairs && (rows == 0 || x.len() >= (rows - 1) * ldx + self.pairs));
        assert!(out.holds(rows * ldo) && !matches!(epilogue, Epilogue::Mask(_)));
        if !has_bf16() {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        tiles(
            (&self.panels, &self.bias, self.pairs),
            rows,
            (x, ldx),
            &mut out,
            epilogue,
            (MR512, 2),
            // SAFETY: the features are present; `tiles` hands each block slices that hold
            // it.
            |t| unsafe { blocks512!(block512_bf16, t) },
        );
        Some(())
    }
}

/// Rounds `rows` rows of `k` floats (`ldx` apart) to bfloat16 pairs, `pairs` words a row
/// (the odd input's partner zero): the scalar form of [`Out::Bf16`], for tests.
#[cfg(test)]
pub(crate) fn to_bf16_pairs(
    x: &[f32],
    rows: usize,
    ldx: usize,
    k: usize,
    pairs: usize,
) -> Vec<u32> {
    let mut out = vec![0u32; rows * pairs];
    for r in 0..rows {
        for i in 0..k {
            out[r * pairs + i / 2] |= bf16_bits(x[r * ldx + i]) << (16 * (i % 2));
        }
    }
    out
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

    /// [`Packed::new`] from the weights transposed, `t` `[k, n]` row-major: each panel
    /// row is 16 consecutive values of `t`.
    pub fn from_transposed(t: &[f32], bias: Option<&[f32]>, n: usize, k: usize) -> Packed {
        let padded = n.div_ceil(NR) * NR;
        let mut panels = vec![0.0f32; padded * k];
        for (kk, row) in t.chunks_exact(n).take(k).enumerate() {
            for (p, values) in row.chunks(NR).enumerate() {
                let at = p * k * NR + kk * NR;
                panels[at..at + values.len()].copy_from_slice(values);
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
    /// CPU has neither AVX-512 nor AVX2 with FMA, or for [`Out::Bf16`] without AVX-512
    /// BF16.
    pub fn forward(
        &self,
        rows: usize,
        x: &[f32],
        ldx: usize,
        mut out: Out,
        epilogue: Epilogue,
    ) -> Option<()> {
        assert!(ldx >= self.k && (rows == 0 || x.len() >= (rows - 1) * ldx + self.k));
        assert!(out.holds(rows * self.stride()));
        if let Epilogue::Mask(m) = epilogue {
            assert!(m.len() >= rows * self.stride() && matches!(out, Out::F32(_)));
        }
        let to_bf16 = matches!(out, Out::Bf16(_));
        if to_bf16 && !has_bf16() {
            return None;
        }
        let operands = (&self.panels[..], &self.bias[..], self.k);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            tiles(
                operands,
                rows,
                (x, ldx),
                &mut out,
                epilogue,
                (MR512, 2),
                |t| {
                    // SAFETY: the features are present (AVX-512 BF16 where the outputs are
                    // bfloat16); `tiles` hands each block slices that hold it.
                    unsafe {
                        if to_bf16 {
                            blocks512!(block512_to_bf16, t)
                        } else {
                            blocks512!(block512, t)
                        }
                    }
                },
            );
            return Some(());
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            tiles(operands, rows, (x, ldx), &mut out, epilogue, (MR, 1), |t| {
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
        let _ = (rows, x, ldx, out, epilogue, operands);
        None
    }
}

/// One block of `M` rows × [`NR`] outputs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block<const M: usize>(t: Tile<f32>) {
    let (k, ldx, ldo, panel, bias) = (t.k, t.ldx, t.ldo, t.panels, t.bias);
    let Out::F32(out) = t.out else {
        unreachable!("bfloat16 outputs run on AVX-512 BF16 only")
    };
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
unsafe fn block512<const M: usize, const P: usize>(t: Tile<f32>) {
    // SAFETY: the caller's.
    unsafe { block512_body::<M, P>(t) }
}

/// [`block512`] storing bfloat16 pairs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn block512_to_bf16<const M: usize, const P: usize>(t: Tile<f32>) {
    // SAFETY: the caller's.
    unsafe { block512_body::<M, P>(t) }
}

/// The body of [`block512`], inlined into callers that enable the features it uses
/// (AVX-512, and AVX-512 BF16 where it stores bfloat16).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn block512_body<const M: usize, const P: usize>(t: Tile<f32>) {
    let (k, ldx, panels) = (t.k, t.ldx, t.panels);
    use std::arch::x86_64::*;
    // SAFETY (whole body): the caller guarantees the lengths checked above.
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut acc = t.start512::<M, P>();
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
        store512(acc, t.out, t.ldo, t.relu, t.mask);
    }
}

/// One block of `M` rows × `P` panels from bfloat16 pairs: `vdpbf16ps` adds two
/// products a lane per instruction.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn block512_bf16<const M: usize, const P: usize>(t: Tile<u32>) {
    let (k, ldx, panels) = (t.k, t.ldx, t.panels);
    use std::arch::x86_64::*;
    // SAFETY (whole body): the caller guarantees the lengths checked above; __m512i and
    // __m512bh are both 64 bytes of lanes.
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut acc = t.start512::<M, P>();
        let (xp, wp) = (t.x.as_ptr(), panels.as_ptr());
        let mut w: [__m512bh; P] = [std::mem::transmute::<__m512, __m512bh>(zero); P];
        for j in 0..k {
            for (q, w) in w.iter_mut().enumerate() {
                *w = std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(
                    wp.add(q * k * NR + j * NR).cast(),
                ));
            }
            for (r, a) in acc.iter_mut().enumerate() {
                let v = std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(
                    *xp.add(r * ldx + j) as i32,
                ));
                for (a, w) in a.iter_mut().zip(&w) {
                    *a = _mm512_dpbf16_ps(*a, v, *w);
                }
            }
        }
        store512(acc, t.out, t.ldo, t.relu, t.mask);
    }
}

/// A block's epilogue and store: ReLU or the ReLU′ mask, then float32 or bfloat16 pairs.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn store512<const M: usize, const P: usize>(
    mut acc: [[std::arch::x86_64::__m512; P]; M],
    mut out: Out,
    ldo: usize,
    relu: bool,
    mask: Option<&[f32]>,
) {
    use std::arch::x86_64::*;
    // SAFETY (whole body): the block's caller guarantees `out` and `mask` hold the block;
    // bfloat16 stores come only from callers with AVX-512 BF16.
    unsafe {
        let zero = _mm512_setzero_ps();
        for (r, a) in acc.iter_mut().enumerate() {
            for (q, a) in a.iter_mut().enumerate() {
                if relu {
                    *a = _mm512_max_ps(*a, zero);
                }
                if let Some(m) = mask {
                    let mv = _mm512_loadu_ps(m.as_ptr().add(r * ldo + q * NR));
                    *a = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(mv, zero), *a);
                }
                match &mut out {
                    Out::F32(o) => _mm512_storeu_ps(o.as_mut_ptr().add(r * ldo + q * NR), *a),
                    Out::Bf16(o) => _mm256_storeu_si256(
                        o.as_mut_ptr().add((r * ldo + q * NR) / 2).cast(),
                        std::mem::transmute::<__m256bh, __m256i>(_mm512_cvtneps_pbh(*a)),
                    ),
                }
            }
        }
    }
}

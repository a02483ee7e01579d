//! The one safe entry to `gemm` for the CPU paths that multiply host matrices (the
//! heads' `gemm` fallback, their weight gradients, the host k-NN's Gram matrix).

use gemm::Parallelism;

/// A matrix in a slice: `(values, row stride, column stride)`.
pub(crate) type Strided<'a, T> = (T, usize, usize);

/// The last index a `rows × cols` matrix with these strides reaches, plus one.
fn extent(rows: usize, cols: usize, rs: usize, cs: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * rs + (cols - 1) * cs + 1
    }
}

/// `dst (+)= lhs · rhs` for an `m × k` `lhs` and a `k × n` `rhs`; added to `dst` where
/// `accumulate`, written over it otherwise (what it held is then not read).
pub(crate) fn matmul(
    (m, n, k): (usize, usize, usize),
    (dst, dst_rs, dst_cs): Strided<&mut [f32]>,
    accumulate: bool,
    (lhs, lhs_rs, lhs_cs): Strided<&[f32]>,
    (rhs, rhs_rs, rhs_cs): Strided<&[f32]>,
    parallelism: Parallelism,
) {
    assert!(dst.len() >= extent(m, n, dst_rs, dst_cs));
    assert!(lhs.len() >= extent(m, k, lhs_rs, lhs_cs));
    assert!(rhs.len() >= extent(k, n, rhs_rs, rhs_cs));
    // SAFETY: the asserts bound every element the strides reach in each matrix.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            dst_cs as isize,
            dst_rs as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

//! Dense GEMM on row-major slices through faer, with one explicit parallelism decision.

use crate::element::Float;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Products with fewer multiply-adds than this run sequentially (thread start-up would dominate).
pub const PARALLEL_GEMM_MIN_FMAS: usize = 1 << 21;

/// Parallelism for a top-level GEMM: faer's rayon path when the product is large *and* we are not already
/// inside a rayon task (parallelism at one level only), sequential otherwise.
pub fn gemm_par(m: usize, n: usize, k: usize) -> bool {
    m.saturating_mul(n).saturating_mul(k) >= PARALLEL_GEMM_MIN_FMAS
        && rayon::current_thread_index().is_none()
}

/// `C = alpha op(A) op(B) (+ C)` for row-major `A`, `B`, `C`; see [`Float::gemm`] for the argument meaning.
///
/// Panics on slice lengths that do not match the sizes: callers (the ops) check shapes first and report
/// them as errors.
#[allow(clippy::too_many_arguments)]
pub fn gemm<T: Float>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    ta: bool,
    b: &[T],
    tb: bool,
    c: &mut [T],
    alpha: T,
    accumulate: bool,
) {
    T::gemm(
        m,
        n,
        k,
        a,
        ta,
        b,
        tb,
        c,
        alpha,
        accumulate,
        gemm_par(m, n, k),
    )
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn faer_gemm<T>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    ta: bool,
    b: &[T],
    tb: bool,
    c: &mut [T],
    alpha: T,
    accumulate: bool,
    parallel: bool,
) where
    T: faer::traits::ComplexField + Copy,
{
    assert_eq!(
        a.len(),
        m * k,
        "gemm: A has {} elements, expected {m}x{k}",
        a.len()
    );
    assert_eq!(
        b.len(),
        k * n,
        "gemm: B has {} elements, expected {k}x{n}",
        b.len()
    );
    assert_eq!(
        c.len(),
        m * n,
        "gemm: C has {} elements, expected {m}x{n}",
        c.len()
    );
    if m == 0 || n == 0 {
        return;
    }
    let a_ref = if ta {
        MatRef::from_row_major_slice(a, k, m).transpose()
    } else {
        MatRef::from_row_major_slice(a, m, k)
    };
    let b_ref = if tb {
        MatRef::from_row_major_slice(b, n, k).transpose()
    } else {
        MatRef::from_row_major_slice(b, k, n)
    };
    let mut c_mut = MatMut::from_row_major_slice_mut(c, m, n);
    let accum = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    if k == 0 {
        if !accumulate {
            c_mut.fill(faer::traits::ComplexField::zero_impl());
        }
        return;
    }
    let par = if parallel { Par::rayon(0) } else { Par::Seq };
    matmul(c_mut, accum, a_ref, b_ref, alpha, par);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f64], ta: bool, b: &[f64], tb: bool) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0;
                for p in 0..k {
                    let av = if ta { a[p * m + i] } else { a[i * k + p] };
                    let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                    s += av * bv;
                }
                c[i * n + j] = s;
            }
        }
        c
    }

    #[test]
    fn gemm_matches_naive_for_all_transposes() {
        let (m, n, k) = (7, 5, 9);
        let a: Vec<f64> = (0..m * k).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let b: Vec<f64> = (0..k * n).map(|i| ((i * 13 % 7) as f64) - 3.0).collect();
        for ta in [false, true] {
            for tb in [false, true] {
                let want = naive(m, n, k, &a, ta, &b, tb);
                let mut c = vec![1.0; m * n];
                gemm(m, n, k, &a, ta, &b, tb, &mut c, 1.0, false);
                assert_eq!(c, want, "ta={ta} tb={tb}");
                gemm(m, n, k, &a, ta, &b, tb, &mut c, 1.0, true);
                let twice: Vec<f64> = want.iter().map(|v| 2.0 * v).collect();
                assert_eq!(c, twice, "accumulate ta={ta} tb={tb}");
            }
        }
    }
}

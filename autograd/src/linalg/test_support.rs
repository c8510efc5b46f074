//! Test helpers of the GEMM kernels: a naive product in f64 and deterministic inputs.

use crate::element::Float;

/// `c0 + alpha op(A) op(B)` (or without `c0`) by the triple loop, in f64.
#[allow(clippy::too_many_arguments)]
pub fn naive<T: Float>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    ta: bool,
    b: &[T],
    tb: bool,
    c0: Option<&[T]>,
    alpha: f64,
) -> Vec<f64> {
    let mut c = vec![0.0; m * n];
    for i in 0..m {
        for j in 0..n {
            let s: f64 = (0..k)
                .map(|p| {
                    let av = if ta { a[p * m + i] } else { a[i * k + p] };
                    let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                    av.to_f64() * bv.to_f64()
                })
                .sum();
            c[i * n + j] = c0.map_or(0.0, |c0| c0[i * n + j].to_f64()) + alpha * s;
        }
    }
    c
}

/// Asserts `got` is within `tol` (relative, absolute below 1) of `want` everywhere.
pub fn assert_close<T: Float>(got: &[T], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (idx, (&g, &w)) in got.iter().zip(want).enumerate() {
        assert!((g.to_f64() - w).abs() <= tol * w.abs().max(1.0), "{what} at {idx}: {} vs {w}", g.to_f64());
    }
}

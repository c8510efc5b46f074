//! `C = alpha A^T B (+ C)` for row-major `A [k, m]`, `B [k, n]` with a long reduction `k`: the weight
//! gradient `dW = X^T dY` of a 1x1 layer over a point cloud (k = points, m and n = channels).
//!
//! GotoBLAS-style: for each block of [`OUT_ROWS`] rows of `C` (the unit of parallel work), for each
//! block of columns and of the reduction, the block of `A^T` is packed into tile-high panels and the
//! block of `B` into tile-wide panels (so each tile reads both contiguously and the panel of `B` stays
//! in L1), and the register tiles add their products into `C`. Each element of `C` is summed over the
//! whole reduction in order by one thread, so the result has the same bits whatever the thread count.
//! Products whose `C` has few rows (long reductions into small weights) are better served by the
//! split-K path of [`super::gemm`].

// BLAS-style kernels take sizes and slices: many arguments by nature.
#![allow(clippy::too_many_arguments)]

use super::tiles::{pack_a_panels, pack_b_panels, reduction_block, tile_for, Tile};
use crate::element::Float;

/// Rows of `C` (columns of `A`) per block: a multiple of every tile height (4, 6, 8, 12, 16).
pub const OUT_ROWS: usize = 192;

/// Columns of `C` per block: a multiple of every panel width (8, 16, 32, 48, 64).
const OUT_COLS: usize = 384;

/// Rows `i0..i0 + rows` of `C` (`out`, `rows x n`, row-major) over reduction rows `p0..p1` of the
/// `[k, m]` and `[k, n]` operands.
fn block<T: Float>(
    tile: Tile<T>,
    (m, n): (usize, usize),
    a: &[T],
    b: &[T],
    alpha: T,
    (i0, rows): (usize, usize),
    (p0, p1): (usize, usize),
    out: &mut [T],
    accumulate: bool,
) {
    let (mr, width) = (tile.mr, tile.width);
    let kc_max = reduction_block::<T>(width);
    let mut a_pack = vec![T::ZERO; rows.div_ceil(mr) * mr * kc_max];
    let mut b_pack = vec![T::ZERO; OUT_COLS.min(n).div_ceil(width) * width * kc_max];
    for j0 in (0..n).step_by(OUT_COLS) {
        let cols = OUT_COLS.min(n - j0);
        for q0 in (p0..p1).step_by(kc_max) {
            let kc = kc_max.min(p1 - q0);
            let load_c = accumulate || q0 > p0;
            pack_a_panels(a, m, (q0, kc), (i0, rows), mr, &mut a_pack);
            pack_b_panels(b, n, alpha, (q0, kc), (j0, cols), width, &mut b_pack);
            for jp in 0..cols.div_ceil(width) {
                let valid = width.min(cols - jp * width);
                let pb = &b_pack[jp * kc * width..(jp + 1) * kc * width];
                for t in 0..rows.div_ceil(mr) {
                    let pa = &a_pack[t * kc * mr..(t + 1) * kc * mr];
                    let cb = &mut out[t * mr * n + j0 + jp * width..];
                    (tile.run)(kc, pa, pb, width, cb, n, mr.min(rows - t * mr), valid, load_c);
                }
            }
        }
    }
}

/// `c [m, n] = alpha a^T b (+ c when accumulate)` with `a [k, m]`, `b [k, n]` row-major; row blocks
/// in parallel when `parallel` (and not already inside a parallel task of ours).
pub fn weight_grad_gemm<T: Float>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    b: &[T],
    c: &mut [T],
    alpha: T,
    accumulate: bool,
    parallel: bool,
) {
    assert!(a.len() >= k * m && b.len() >= k * n && c.len() >= m * n, "weight_grad_gemm: slices too short");
    let c = &mut c[..m * n];
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c.fill(T::ZERO);
        }
        return;
    }
    let tile = tile_for::<T>(n);
    let run = |(blk, out): (usize, &mut [T])| {
        let rows = out.len() / n;
        crate::parallel::in_task(|| block(tile, (m, n), a, b, alpha, (blk * OUT_ROWS, rows), (0, k), out, accumulate))
    };
    if parallel && !crate::parallel::is_in_task() {
        use rayon::prelude::*;
        c.par_chunks_mut(OUT_ROWS * n).enumerate().for_each(run);
    } else {
        c.chunks_mut(OUT_ROWS * n).enumerate().for_each(run);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::test_support::{assert_close, naive, values};

    /// Odd sizes and edges: m off the tile height and the row block, n across tile shapes and the
    /// column block, k across reduction blocks, n = 1, m = 1, k = 1, k = 0.
    const SIZES: [(usize, usize, usize); 12] = [
        (7, 5, 9),
        (1, 1, 1),
        (13, 19, 3000),
        (OUT_ROWS + 5, 60, 300),
        (50, 1, 17),
        (1, 33, 1000),
        (37, OUT_COLS + 70, 200),
        (24, 48, 129),
        (9, 16, 1025),
        (100, 64, 64),
        (5, 9, 0),
        (8 * OUT_ROWS + 3, 32, 40),
    ];

    fn check_against_naive<T: Float>(tol: f64) {
        for (m, n, k) in SIZES {
            for accumulate in [false, true] {
                let (a, b, c0) = (values::<T>(k * m, 1), values::<T>(k * n, 2), values::<T>(m * n, 3));
                let mut c = c0.clone();
                weight_grad_gemm(m, n, k, &a, &b, &mut c, T::from_f64(0.5), accumulate, false);
                let want = naive(m, n, k, &a, true, &b, false, accumulate.then_some(&c0[..]), 0.5);
                assert_close(&c, &want, tol, &format!("{} {m}x{n}x{k} acc={accumulate}", T::NAME));
            }
        }
    }

    #[test]
    fn f32_matches_a_naive_product() {
        check_against_naive::<f32>(1e-5);
    }

    #[test]
    fn f64_matches_a_naive_product() {
        check_against_naive::<f64>(1e-12);
    }

    #[test]
    fn one_and_two_threads_give_the_same_bits() {
        // Values that are not exactly representable, so a changed summation order would show.
        for (m, n, k) in [(4 * OUT_ROWS + 7, 70, 700), (OUT_ROWS + 1, OUT_COLS + 20, 300)] {
            let a: Vec<f32> = (0..k * m).map(|i| ((i as f32) * 0.618).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| ((i as f32) * 0.377).cos()).collect();
            let run = |threads: usize, parallel: bool| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut c = vec![0.25f32; m * n];
                pool.install(|| weight_grad_gemm(m, n, k, &a, &b, &mut c, 1.0, true, parallel));
                c.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
            };
            let one = run(1, true);
            assert_eq!(one, run(2, true), "{m}x{n}x{k}");
            assert_eq!(one, run(1, false), "{m}x{n}x{k}");
        }
    }
}

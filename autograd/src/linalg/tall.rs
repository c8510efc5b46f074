//! `C = alpha A op(B) (+ C)` for a tall row-major `A [m, k]` (m in the thousands, k and n at most a
//! few thousand): the shape of the forward `Y = X W` and the input gradient `dX = dY W^T` of a 1x1
//! layer over a point cloud. `op(B)` is packed once per call (scaled by `alpha`, in column panels as
//! wide as the register tile); rows of `A` are read in place and streamed through the tiles.
//!
//! Rows are cut into fixed blocks of [`ROW_BLOCK`], the unit of parallel work: every row of `C` goes
//! through the same tile with the same reduction order whatever the thread count, so the result has the
//! same bits for any number of threads.

// BLAS-style kernels take sizes and slices: many arguments by nature.
#![allow(clippy::too_many_arguments)]

use super::tiles::{pack_b_panels, reduction_block, tile_for, Tile};
use crate::element::Float;

/// Rows of `C` per block (a multiple of every tile height: 4, 6, 8, 12, 16).
pub const ROW_BLOCK: usize = 192;

/// `C [m, n] (+)= A [m, k] * packed` (the whole of `op(B)` in panels) through `tile`. Rows past a
/// multiple of the tile height at the end go through a zero-padded copy.
fn blocked<T: Float>(
    tile: Tile<T>,
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    packed: &[T],
    c: &mut [T],
    accumulate: bool,
) {
    let (mr, width) = (tile.mr, tile.width);
    let kc_max = reduction_block::<T>(width);
    let full = m / mr * mr;
    let mut tail = Vec::new();
    for p0 in (0..k).step_by(kc_max) {
        let kc = kc_max.min(k - p0);
        let load_c = accumulate || p0 > 0;
        if full < m {
            // The last rows, zero-padded to a whole tile, laid out kc apart.
            tail.clear();
            tail.resize(mr * kc, T::ZERO);
            for r in 0..m - full {
                tail[r * kc..(r + 1) * kc].copy_from_slice(&a[(full + r) * k + p0..(full + r) * k + p0 + kc]);
            }
        }
        for jp in 0..n.div_ceil(width) {
            let (j0, cols) = (jp * width, width.min(n - jp * width));
            let pb = &packed[(jp * k + p0) * width..(jp + 1) * k * width];
            for i0 in (0..m).step_by(mr) {
                let rows = mr.min(m - i0);
                let cb = &mut c[i0 * n + j0..];
                if rows == mr {
                    (tile.run)(kc, &a[i0 * k + p0..], k, pb, width, cb, n, rows, cols, load_c);
                } else {
                    (tile.run)(kc, &tail, kc, pb, width, cb, n, rows, cols, load_c);
                }
            }
        }
    }
}

/// `C [m, n] = alpha A op(B) (+ C when accumulate)` for a row-major `A [m, k]`, `op(B) [k, n]` (`B`
/// stored `[k, n]`, or `[n, k]` when `tb`); rows in parallel blocks of [`ROW_BLOCK`] when `parallel`
/// (and not already inside a parallel task of ours).
pub fn tall_gemm<T: Float>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    b: &[T],
    tb: bool,
    c: &mut [T],
    alpha: T,
    accumulate: bool,
    parallel: bool,
) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n, "tall_gemm: slices shorter than the sizes");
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
    let tile = tile_for::<T>(n, false);
    let mut packed = vec![T::ZERO; n.div_ceil(tile.width) * k * tile.width];
    pack_b_panels(b, k, n, tb, alpha, (0, k), (0, n), tile.width, &mut packed);
    let block = |rows: &mut [T], i0: usize| {
        let mb = rows.len() / n;
        blocked(tile, mb, n, k, &a[i0 * k..(i0 + mb) * k], &packed, rows, accumulate);
    };
    if parallel && !crate::parallel::is_in_task() {
        use rayon::prelude::*;
        c.par_chunks_mut(ROW_BLOCK * n)
            .enumerate()
            .for_each(|(blk, rows)| crate::parallel::in_task(|| block(rows, blk * ROW_BLOCK)));
    } else {
        c.chunks_mut(ROW_BLOCK * n).enumerate().for_each(|(blk, rows)| block(rows, blk * ROW_BLOCK));
    }
}

#[cfg(test)]
mod tests {
    use super::super::tiles::portable;
    use super::*;
    use crate::linalg::test_support::{assert_close, naive, values};

    /// Odd sizes and edges: rows not a multiple of the tile or the row block, n across tile shapes and
    /// panel edges, k across reduction blocks, n = 1, k = 1, k = 0.
    const SIZES: [(usize, usize, usize); 12] = [
        (7, 5, 9),
        (1, 1, 1),
        (ROW_BLOCK + 13, 19, 300),
        (2 * ROW_BLOCK + 5, 60, 130),
        (50, 1, 17),
        (61, 33, 1),
        (37, 130, 600),
        (24, 48, 129),
        (13, 16, 1100),
        (100, 64, 64),
        (5, 9, 0),
        (ROW_BLOCK, 32, 257),
    ];

    fn check_against_naive<T: Float>(tol: f64) {
        for (m, n, k) in SIZES {
            for tb in [false, true] {
                for accumulate in [false, true] {
                    let (a, b, c0) = (values::<T>(m * k, 1), values::<T>(k * n, 2), values::<T>(m * n, 3));
                    let mut c = c0.clone();
                    tall_gemm(m, n, k, &a, &b, tb, &mut c, T::from_f64(0.5), accumulate, false);
                    let want = naive(m, n, k, &a, false, &b, tb, accumulate.then_some(&c0[..]), 0.5);
                    assert_close(&c, &want, tol, &format!("{} {m}x{n}x{k} tb={tb} acc={accumulate}", T::NAME));
                }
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
    fn the_portable_tile_matches_a_naive_product() {
        for (m, n, k) in SIZES {
            let (a, b) = (values::<f32>(m * k, 4), values::<f32>(k * n, 5));
            let tile = portable::<f32>(false);
            let mut packed = vec![0f32; n.div_ceil(tile.width) * k * tile.width];
            pack_b_panels(&b, k, n, false, 1.0, (0, k), (0, n), tile.width, &mut packed);
            let mut c = vec![0f32; m * n];
            blocked(tile, m, n, k, &a, &packed, &mut c, false);
            assert_close(&c, &naive(m, n, k, &a, false, &b, false, None, 1.0), 1e-5, &format!("{m}x{n}x{k}"));
        }
    }

    #[test]
    fn one_and_two_threads_give_the_same_bits() {
        // Values that are not exactly representable, so a changed summation order would show.
        let (m, n, k) = (3 * ROW_BLOCK + 7, 70, 300);
        let a: Vec<f32> = (0..m * k).map(|i| ((i as f32) * 0.618).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i as f32) * 0.377).cos()).collect();
        for tb in [false, true] {
            let run = |threads: usize, parallel: bool| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                let mut c = vec![0f32; m * n];
                pool.install(|| tall_gemm(m, n, k, &a, &b, tb, &mut c, 1.0, false, parallel));
                c.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
            };
            let one = run(1, true);
            assert_eq!(one, run(2, true), "tb={tb}");
            assert_eq!(one, run(1, false), "tb={tb}");
        }
    }
}

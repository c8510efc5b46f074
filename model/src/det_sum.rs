//! Deterministic f64 sums of per-item terms: fixed-size chunks (parallel when large), combined in chunk
//! order, so the result does not depend on the thread count.

use autograd::parallel::{worth_parallel, CHUNK};
use rayon::prelude::*;

/// `sum_{i < n} f(i)` in f64, over fixed chunks of [`CHUNK`] items added in order.
pub fn sum_f64(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let chunk = |c: usize| {
        let end = ((c + 1) * CHUNK).min(n);
        (c * CHUNK..end).fold(0.0, |s, i| s + f(i))
    };
    let chunks = n.div_ceil(CHUNK);
    if worth_parallel(n) {
        let parts: Vec<f64> = (0..chunks).into_par_iter().map(chunk).collect();
        parts.into_iter().fold(0.0, |s, v| s + v)
    } else {
        (0..chunks).map(chunk).fold(0.0, |s, v| s + v)
    }
}

/// Column sums in f64 of `f(row, col)` over `rows` rows and `cols` columns: blocks of rows summed
/// separately (parallel when large) and added in block order.
pub fn column_sums_f64(rows: usize, cols: usize, f: impl Fn(usize, &mut [f64]) + Sync) -> Vec<f64> {
    const BLOCK_ROWS: usize = 256;
    let block = |b: usize| {
        let mut acc = vec![0.0; cols];
        let end = ((b + 1) * BLOCK_ROWS).min(rows);
        for r in b * BLOCK_ROWS..end {
            f(r, &mut acc);
        }
        acc
    };
    let nblocks = rows.div_ceil(BLOCK_ROWS);
    let parts: Vec<Vec<f64>> = if worth_parallel(rows * cols) {
        (0..nblocks).into_par_iter().map(block).collect()
    } else {
        (0..nblocks).map(block).collect()
    };
    let mut out = vec![0.0; cols];
    for p in parts {
        for (o, v) in out.iter_mut().zip(p) {
            *o += v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_are_thread_independent_and_correct() {
        let n = 100_000;
        let f = |i: usize| ((i * 7919) % 1000) as f64 * 1e-3 - 0.4;
        let run = |t: usize| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| sum_f64(n, f));
        assert_eq!(run(1).to_bits(), run(2).to_bits());
        let naive: f64 = (0..n).map(f).sum();
        assert!((run(2) - naive).abs() < 1e-8);
        let cs = column_sums_f64(3000, 3, |r, acc| {
            for (c, a) in acc.iter_mut().enumerate() {
                *a += (r * (c + 1)) as f64;
            }
        });
        let s = (0..3000).sum::<usize>() as f64;
        assert_eq!(cs, vec![s, 2.0 * s, 3.0 * s]);
    }
}

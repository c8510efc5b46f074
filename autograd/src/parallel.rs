//! Deterministic CPU kernels: sequential below a size threshold, rayon over fixed-size chunks above it.
//!
//! Chunk boundaries depend only on the data size, never on the thread count, and partial results are
//! combined in chunk order, so every result is bit-identical whatever the number of threads.

use crate::element::Float;
use rayon::prelude::*;
use std::cell::Cell;

thread_local! {
    static IN_TASK: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` marked as the body of a parallel task: GEMMs (and our other kernels) called inside run
/// sequentially, so parallelism stays at one level. Wrap the per-task closure of your own `par_iter`s in it.
pub fn in_task<R>(f: impl FnOnce() -> R) -> R {
    let _restore = TaskFlagGuard { was: IN_TASK.with(|t| t.replace(true)) };
    f()
}

/// Restores the worker's task flag when dropped, also when the task panics (rayon re-raises the panic
/// on the caller, but the worker thread lives on and must not stay marked).
struct TaskFlagGuard {
    was: bool,
}

impl Drop for TaskFlagGuard {
    fn drop(&mut self) {
        IN_TASK.with(|t| t.set(self.was));
    }
}

/// True inside [`in_task`].
pub fn is_in_task() -> bool {
    IN_TASK.with(|t| t.get())
}

/// Inputs with fewer elements than this run on the calling thread.
pub(crate) const PAR_MIN_ELEMS: usize = 1 << 15;
/// Fixed chunk length of parallel elementwise kernels and of chunked reductions.
pub(crate) const CHUNK: usize = 1 << 13;

/// True when `n` elements of work are worth spreading over threads.
pub fn worth_parallel(n: usize) -> bool {
    n >= PAR_MIN_ELEMS && rayon::current_num_threads() > 1 && !is_in_task()
}

/// `out[i] = f(i)` for `i < n`.
pub fn map_index<U: Send + Sync + Copy + Default>(n: usize, f: impl Fn(usize) -> U + Sync) -> Vec<U> {
    let mut out = vec![U::default(); n];
    if worth_parallel(n) {
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ch)| {
            in_task(|| {
                for (j, o) in ch.iter_mut().enumerate() {
                    *o = f(c * CHUNK + j);
                }
            })
        });
    } else {
        for (i, o) in out.iter_mut().enumerate() {
            *o = f(i);
        }
    }
    out
}

/// `out[i] = f(a[i])`.
pub(crate) fn map_slice<T: Float, U: Float>(a: &[T], f: impl Fn(T) -> U + Sync) -> Vec<U> {
    if worth_parallel(a.len()) {
        let mut out = vec![U::ZERO; a.len()];
        out.par_chunks_mut(CHUNK).zip(a.par_chunks(CHUNK)).for_each(|(o, x)| {
            for (o, &x) in o.iter_mut().zip(x) {
                *o = f(x);
            }
        });
        out
    } else {
        a.iter().map(|&x| f(x)).collect()
    }
}

/// `out[i] = f(a[i], b[i])`.
pub(crate) fn zip_slices<T: Float>(a: &[T], b: &[T], f: impl Fn(T, T) -> T + Sync) -> Vec<T> {
    assert_eq!(a.len(), b.len());
    if worth_parallel(a.len()) {
        let mut out = vec![T::ZERO; a.len()];
        out.par_chunks_mut(CHUNK).zip(a.par_chunks(CHUNK).zip(b.par_chunks(CHUNK))).for_each(|(o, (x, y))| {
            for ((o, &x), &y) in o.iter_mut().zip(x).zip(y) {
                *o = f(x, y);
            }
        });
        out
    } else {
        a.iter().zip(b).map(|(&x, &y)| f(x, y)).collect()
    }
}

/// `a[i] = f(a[i], b[i])` in place.
pub(crate) fn zip_in_place<T: Float>(a: &mut [T], b: &[T], f: impl Fn(T, T) -> T + Sync) {
    assert_eq!(a.len(), b.len());
    if worth_parallel(a.len()) {
        a.par_chunks_mut(CHUNK).zip(b.par_chunks(CHUNK)).for_each(|(x, y)| {
            for (x, &y) in x.iter_mut().zip(y) {
                *x = f(*x, y);
            }
        });
    } else {
        for (x, &y) in a.iter_mut().zip(b) {
            *x = f(*x, y);
        }
    }
}

/// Sum of all elements: partial sums over fixed chunks, added in chunk order.
pub(crate) fn sum<T: Float>(a: &[T]) -> T {
    let partial = |c: &[T]| c.iter().fold(T::ZERO, |s, &v| s + v);
    if worth_parallel(a.len()) {
        let parts: Vec<T> = a.par_chunks(CHUNK).map(partial).collect();
        parts.into_iter().fold(T::ZERO, |s, v| s + v)
    } else {
        a.chunks(CHUNK).map(partial).fold(T::ZERO, |s, v| s + v)
    }
}

/// Runs `f(row_index, row)` for every `row_len`-long row of `out`, in parallel when large.
pub fn for_each_row<T: Send>(out: &mut [T], row_len: usize, f: impl Fn(usize, &mut [T]) + Sync) {
    if row_len == 0 {
        return;
    }
    if worth_parallel(out.len()) {
        let rows_per_task = (CHUNK / row_len).max(1);
        out.par_chunks_mut(rows_per_task * row_len).enumerate().for_each(|(c, block)| {
            in_task(|| {
                for (j, row) in block.chunks_mut(row_len).enumerate() {
                    f(c * rows_per_task + j, row);
                }
            })
        });
    } else {
        for (i, row) in out.chunks_mut(row_len).enumerate() {
            f(i, row);
        }
    }
}

/// Column sums of a row-major `[rows, cols]` matrix: partial sums over fixed blocks of rows, added in
/// block order (deterministic whatever the thread count).
pub fn column_sums<T: Float>(a: &[T], rows: usize, cols: usize) -> Vec<T> {
    column_sums_by(rows, cols, 512, |r, acc| {
        for (s, &v) in acc.iter_mut().zip(&a[r * cols..(r + 1) * cols]) {
            *s += v;
        }
    })
}

/// Rows per block of the f64 statistics column sums (batch-norm moments, linear bias gradients).
pub const STAT_BLOCK_ROWS: usize = 256;

/// Column sums of per-row terms: `add_row(r, acc)` adds row `r` into the `cols`-long `acc`; blocks of
/// `block_rows` rows are summed separately (parallel when large) and added in block order, so the result
/// depends on `block_rows` but never on the thread count.
pub fn column_sums_by<T: Float>(
    rows: usize,
    cols: usize,
    block_rows: usize,
    add_row: impl Fn(usize, &mut [T]) + Sync,
) -> Vec<T> {
    let block = |b: usize| {
        let mut acc = vec![T::ZERO; cols];
        let end = ((b + 1) * block_rows).min(rows);
        for r in b * block_rows..end {
            add_row(r, &mut acc);
        }
        acc
    };
    let nblocks = rows.div_ceil(block_rows);
    let parts: Vec<Vec<T>> = if worth_parallel(rows * cols) {
        (0..nblocks).into_par_iter().map(block).collect()
    } else {
        (0..nblocks).map(block).collect()
    };
    let mut out = vec![T::ZERO; cols];
    for p in parts {
        for (o, v) in out.iter_mut().zip(p) {
            *o += v;
        }
    }
    out
}

/// `sum_{i < n} term(i)` over fixed chunks of `CHUNK` items (parallel when large), added in chunk order.
pub fn sum_by<T: Float>(n: usize, term: impl Fn(usize) -> T + Sync) -> T {
    let chunk = |c: usize| {
        let end = ((c + 1) * CHUNK).min(n);
        (c * CHUNK..end).fold(T::ZERO, |s, i| s + term(i))
    };
    let chunks = n.div_ceil(CHUNK);
    if worth_parallel(n) {
        let parts: Vec<T> = (0..chunks).into_par_iter().map(chunk).collect();
        parts.into_iter().fold(T::ZERO, |s, v| s + v)
    } else {
        (0..chunks).map(chunk).fold(T::ZERO, |s, v| s + v)
    }
}

/// Minimum rayon split length for callers' own `par_iter`s: 1 normally, `usize::MAX` (no split: run on
/// this thread) inside a task, so parallelism stays at one level.
pub fn split_min_len() -> usize {
    if is_in_task() {
        usize::MAX
    } else {
        1
    }
}

/// `rayon::join`, or the two closures one after the other inside a task.
pub fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if is_in_task() {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_are_thread_independent_and_correct() {
        let n = 100_000;
        let f = |i: usize| ((i * 7919) % 1000) as f64 * 1e-3 - 0.4;
        let run = |t: usize| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(|| sum_by(n, f));
        assert_eq!(run(1).to_bits(), run(2).to_bits());
        let naive: f64 = (0..n).map(f).sum();
        assert!((run(2) - naive).abs() < 1e-8);
        let cs = column_sums_by(3000, 3, 256, |r, acc: &mut [f64]| {
            for (c, a) in acc.iter_mut().enumerate() {
                *a += (r * (c + 1)) as f64;
            }
        });
        let s = (0..3000).sum::<usize>() as f64;
        assert_eq!(cs, vec![s, 2.0 * s, 3.0 * s]);
        let m: Vec<f64> = (0..3000 * 3).map(|i| (i % 3 * (i / 3)) as f64).collect();
        assert_eq!(column_sums(&m, 3000, 3), vec![0.0, s, 2.0 * s]);
    }

    #[test]
    fn in_task_flag_is_restored_after_a_panic() {
        assert!(!is_in_task());
        let caught = std::panic::catch_unwind(|| in_task(|| panic!("task failed")));
        assert!(caught.is_err());
        assert!(!is_in_task(), "the flag stayed set on this thread after the panic");
        in_task(|| {
            assert!(is_in_task());
            let _ = std::panic::catch_unwind(|| in_task(|| panic!("nested")));
            assert!(is_in_task(), "a nested panic must restore the outer task's flag, not clear it");
        });
        assert!(!is_in_task());
    }
}

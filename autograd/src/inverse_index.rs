//! The inverse of an index list (its CSR transpose): for each target row, the positions that point at it.
//!
//! Scatter-adds (the backward of a row gather, of KPConv, max-pool and upsampling) go through this index:
//! each target row is written by exactly one task, which sums its incoming positions in ascending order. No
//! atomics, so the result is the same for any thread count.

use crate::element::Float;
use crate::parallel;
use rayon::prelude::*;

/// CSR transpose of a flat index list over `n_rows` targets: `slots_of(r)` lists the positions `p`
/// (ascending) with `index[p] == r`; entries `>= n_rows` (a shadow or padding index) are left out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InverseIndex {
    offsets: Vec<u32>,
    slots: Vec<u32>,
}

/// Below this many positions the transpose is built on one thread (task start-up would dominate).
const PARALLEL_MIN_SLOTS: usize = 1 << 16;

impl InverseIndex {
    /// Builds the transpose of `index` over `n_rows` targets; entries `>= n_rows` are dropped (the shadow).
    /// Positions are stored as `u32`: the caller guarantees `index.len() < 2^32`.
    pub fn build(index: &[u32], n_rows: usize) -> Self {
        debug_assert!(index.len() <= u32::MAX as usize);
        let counts = if index.len() < PARALLEL_MIN_SLOTS || parallel::is_in_task() {
            count(index, n_rows)
        } else {
            // Counting in fixed chunks, then adding the chunk histograms: integers, so any combination
            // order gives the same counts.
            index.par_chunks(PARALLEL_MIN_SLOTS).map(|c| count(c, n_rows)).reduce(
                || vec![0u32; n_rows],
                |mut a, b| {
                    a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                    a
                },
            )
        };
        let mut offsets = Vec::with_capacity(n_rows + 1);
        let mut total = 0u32;
        offsets.push(0);
        for c in &counts {
            total += c;
            offsets.push(total);
        }
        let mut fill: Vec<u32> = offsets[..n_rows].to_vec();
        let mut slots = vec![0u32; total as usize];
        for (p, &r) in index.iter().enumerate() {
            if (r as usize) < n_rows {
                let f = &mut fill[r as usize];
                slots[*f as usize] = p as u32;
                *f += 1;
            }
        }
        InverseIndex { offsets, slots }
    }

    /// The positions (ascending) whose entry is target row `r`.
    #[inline]
    pub fn slots_of(&self, r: usize) -> &[u32] {
        &self.slots[self.offsets[r] as usize..self.offsets[r + 1] as usize]
    }

    /// Number of target rows (rows of the transpose).
    pub(crate) fn n_rows(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of entries kept (those below `n_rows`).
    pub fn n_entries(&self) -> usize {
        self.slots.len()
    }

    /// `out[r] = sum over p pointing at r of src[p]`, rows of `cols` elements, added in ascending `p`.
    pub(crate) fn scatter_add<T: Float>(&self, src: &[T], cols: usize) -> Vec<T> {
        let mut out = vec![T::ZERO; self.n_rows() * cols];
        parallel::for_each_row(&mut out, cols, |r, row| {
            for &p in self.slots_of(r) {
                let s = &src[p as usize * cols..(p as usize + 1) * cols];
                for (o, &v) in row.iter_mut().zip(s) {
                    *o += v;
                }
            }
        });
        out
    }
}

fn count(index: &[u32], n_rows: usize) -> Vec<u32> {
    let mut c = vec![0u32; n_rows];
    for &r in index {
        if (r as usize) < n_rows {
            c[r as usize] += 1;
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_lists_slots_in_order_and_drops_the_shadow() {
        // 3 queries x 2 slots over 3 supports, shadow = 3.
        let idx = [1, 0, 2, 1, 1, 3];
        let inv = InverseIndex::build(&idx, 3);
        assert_eq!(inv.slots_of(0), &[1]);
        assert_eq!(inv.slots_of(1), &[0, 3, 4]);
        assert_eq!(inv.slots_of(2), &[2]);
        assert_eq!(inv.n_entries(), 5);
        assert_eq!(inv.n_rows(), 3);
        let sums = inv.scatter_add(&[1.0f64, 2.0, 4.0, 8.0, 16.0, 32.0], 1);
        assert_eq!(sums, vec![2.0, 25.0, 4.0]);
    }

    #[test]
    fn parallel_build_matches_sequential() {
        let n_rows = 1000;
        let idx: Vec<u32> = (0..300_000u64).map(|i| ((i * 2654435761) % 1001) as u32).collect();
        let seq = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| InverseIndex::build(&idx, n_rows));
        let par = InverseIndex::build(&idx, n_rows);
        assert_eq!(seq, par);
        for m in 0..n_rows {
            let s = par.slots_of(m);
            assert!(s.windows(2).all(|w| w[0] < w[1]));
            assert!(s.iter().all(|&k| idx[k as usize] as usize == m));
        }
        let total: usize = (0..n_rows).map(|m| par.slots_of(m).len()).sum();
        assert_eq!(total, idx.iter().filter(|&&m| (m as usize) < n_rows).count());
    }
}

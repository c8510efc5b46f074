//! The inverse of a neighbour list (its CSR transpose): for each support point, the query slots that read it.
//!
//! The backward passes of KPConv, max-pool and upsampling scatter gradients from query slots to support
//! rows. Going through this index, each support row is written by exactly one task, which sums its incoming
//! slots in ascending slot order: no atomics and the same result for any thread count.

use rayon::prelude::*;

/// CSR transpose of an `[n_query, h]` neighbour matrix: `slots_of(m)` lists the flat slots `i * h + j`
/// (ascending) whose entry is support `m`; shadow entries (`>= n_support`) are left out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InverseIndex {
    offsets: Vec<u32>,
    slots: Vec<u32>,
}

/// Below this many slots the transpose is built on one thread (task start-up would dominate).
const PARALLEL_MIN_SLOTS: usize = 1 << 16;

impl InverseIndex {
    /// Builds the transpose of `idx` (flat `[n_query * h]`, values `<= n_support`; larger values are dropped
    /// like the shadow). The caller guarantees `idx.len() < 2^32`.
    pub fn build(idx: &[u32], n_support: usize) -> Self {
        debug_assert!(idx.len() <= u32::MAX as usize);
        let counts = if idx.len() < PARALLEL_MIN_SLOTS {
            count(idx, n_support)
        } else {
            // Counting in fixed chunks, then adding the chunk histograms in order: integers, so any
            // combination order gives the same counts.
            idx.par_chunks(PARALLEL_MIN_SLOTS).map(|c| count(c, n_support)).reduce(
                || vec![0u32; n_support],
                |mut a, b| {
                    a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                    a
                },
            )
        };
        let mut offsets = Vec::with_capacity(n_support + 1);
        let mut total = 0u32;
        offsets.push(0);
        for c in &counts {
            total += c;
            offsets.push(total);
        }
        let mut fill: Vec<u32> = offsets[..n_support].to_vec();
        let mut slots = vec![0u32; total as usize];
        for (s, &m) in idx.iter().enumerate() {
            if (m as usize) < n_support {
                let f = &mut fill[m as usize];
                slots[*f as usize] = s as u32;
                *f += 1;
            }
        }
        InverseIndex { offsets, slots }
    }

    /// The flat query slots (`i * h + j`, ascending) that read support point `m`.
    #[inline]
    pub fn slots_of(&self, m: usize) -> &[u32] {
        &self.slots[self.offsets[m] as usize..self.offsets[m + 1] as usize]
    }

    /// Number of support points (rows of the transpose).
    pub fn n_support(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of non-shadow entries.
    pub fn n_entries(&self) -> usize {
        self.slots.len()
    }

    /// Start offsets: `offsets()[m]..offsets()[m + 1]` indexes `slots()` for support `m`.
    pub fn offsets(&self) -> &[u32] {
        &self.offsets
    }

    /// All slots, grouped by support point.
    pub fn slots(&self) -> &[u32] {
        &self.slots
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        4 * (self.offsets.capacity() + self.slots.capacity())
    }
}

fn count(idx: &[u32], n_support: usize) -> Vec<u32> {
    let mut c = vec![0u32; n_support];
    for &m in idx {
        if (m as usize) < n_support {
            c[m as usize] += 1;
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
    }

    #[test]
    fn parallel_build_matches_sequential() {
        let n_support = 1000;
        let idx: Vec<u32> = (0..300_000u64).map(|i| ((i * 2654435761) % 1001) as u32).collect();
        let seq = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| InverseIndex::build(&idx, n_support));
        let par = InverseIndex::build(&idx, n_support);
        assert_eq!(seq, par);
        for m in 0..n_support {
            let s = par.slots_of(m);
            assert!(s.windows(2).all(|w| w[0] < w[1]));
            assert!(s.iter().all(|&k| idx[k as usize] as usize == m));
        }
        let total: usize = (0..n_support).map(|m| par.slots_of(m).len()).sum();
        assert_eq!(total, idx.iter().filter(|&&m| (m as usize) < n_support).count());
    }
}

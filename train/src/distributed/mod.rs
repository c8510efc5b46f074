//! Data-parallel training: the scans of a step are split between ranks (processes, possibly on several
//! hosts), each rank adds the gradients of its own scans in scan order, and a [`GradSync`] adds the ranks'
//! sums in rank order, so every rank holds the same total, bit for bit, and applies the same update.
//!
//! Why a fixed order: f32 addition is not associative, and `MPI_Allreduce` does not promise an order for
//! more than two ranks (implementations switch between tree and ring algorithms by message size). The sum
//! here is always the left fold `((s_0 + s_1) + s_2) + ...` over ranks, element by element; how a
//! [`GradSync`] moves the data (buckets, rings) may change, that fold may not. With one scan per rank this
//! is the fold a single process with `optim.batch_scans = R` computes, hence the same weights.
//!
//! Implementations: [`SingleProcess`] (the default: one rank, nothing to exchange), [`local::LocalRanks`]
//! (ranks as threads of one process, for tests of the protocol) and, with the cargo feature `mpi`,
//! [`mpi::MpiSync`] (reduce-scatter of fixed buckets summed in rank order, then all-gather).

pub mod local;
#[cfg(feature = "mpi")]
pub mod mpi;

use crate::error::{Result, TrainError};
use std::ops::Range;

/// A failed exchange between ranks.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("gradient exchange: {0}")]
pub struct SyncError(pub(crate) String);

/// How the ranks of a data-parallel run exchange gradients and small messages. Every rank calls the same
/// methods in the same order (they are collective).
pub trait GradSync {
    /// This process's rank, `0..ranks()`.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn ranks(&self) -> usize;
    /// Replaces `values` on every rank by the element-wise sum over ranks added in rank order (the left
    /// fold of `sum_in_rank_order`). Every rank passes the same length.
    fn sum_in_rank_order(&self, values: &mut [f32]) -> Result<(), SyncError>;
    /// Every rank's `local` bytes, indexed by rank (small messages: step reports, statistics).
    fn all_gather_bytes(&self, local: &[u8]) -> Result<Vec<Vec<u8>>, SyncError>;

    /// Waits until every rank has reached this call.
    fn barrier(&self) -> Result<(), SyncError> {
        self.all_gather_bytes(&[]).map(|_| ())
    }

    /// Rank 0's `bytes` on every rank (the others' arguments are ignored).
    fn share_from_rank0(&self, bytes: &[u8]) -> Result<Vec<u8>, SyncError> {
        let mine = if self.rank() == 0 { bytes } else { &[] };
        let mut all = self.all_gather_bytes(mine)?;
        if all.is_empty() {
            return Err(SyncError("no rank 0 in the gather".into()));
        }
        Ok(all.swap_remove(0))
    }
}

/// One process, the whole batch: the sum over ranks is the rank's own sum.
#[derive(Clone, Copy, Debug, Default)]
pub struct SingleProcess;

impl GradSync for SingleProcess {
    fn rank(&self) -> usize {
        0
    }
    fn ranks(&self) -> usize {
        1
    }
    fn sum_in_rank_order(&self, _values: &mut [f32]) -> Result<(), SyncError> {
        Ok(())
    }
    fn all_gather_bytes(&self, local: &[u8]) -> Result<Vec<Vec<u8>>, SyncError> {
        Ok(vec![local.to_vec()])
    }
}

/// `out = parts[0]; out += parts[1]; ...`: the one summation order of this module.
pub(crate) fn sum_in_rank_order(parts: &[&[f32]], out: &mut [f32]) {
    let Some((first, rest)) = parts.split_first() else { return };
    out.copy_from_slice(first);
    for p in rest {
        for (o, v) in out.iter_mut().zip(p.iter()) {
            *o += *v;
        }
    }
}

/// The slots `0..batch_scans` of a step's batch that `rank` of `ranks` trains on: a contiguous block of
/// `batch_scans / ranks`, so the slots in rank order are the slots in batch order.
pub(crate) fn shard(batch_scans: usize, ranks: usize, rank: usize) -> Result<Range<usize>> {
    if ranks == 0 || rank >= ranks {
        return Err(TrainError::invalid("shard", format!("rank {rank} of {ranks} ranks")));
    }
    if batch_scans == 0 || !batch_scans.is_multiple_of(ranks) {
        return Err(TrainError::config(
            "optim.batch_scans",
            format!(
                "= {batch_scans} scans per step cannot be split evenly between {ranks} ranks: choose a multiple of \
                 {ranks} (e.g. --batch-scans {ranks} for one scan per rank)"
            ),
        ));
    }
    let k = batch_scans / ranks;
    Ok(rank * k..(rank + 1) * k)
}

/// The index of the sample in slot `slot` of the batch of 0-based step `step`: `step * batch_scans +
/// slot`. The data loader draws scan and augmentation from it (with one scan per step it is the step).
pub fn sample_index(step: u64, slot: usize, batch_scans: usize) -> u64 {
    step * batch_scans as u64 + slot as u64
}

/// The elements `[j n / R, (j + 1) n / R)` of an `n`-vector that bucket `j` of `ranks` covers.
pub(crate) fn bucket(n: usize, ranks: usize, j: usize) -> Range<usize> {
    (j * n / ranks)..((j + 1) * n / ranks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_batch_in_order() {
        assert_eq!(shard(1, 1, 0).unwrap(), 0..1);
        assert_eq!(shard(4, 2, 0).unwrap(), 0..2);
        assert_eq!(shard(4, 2, 1).unwrap(), 2..4);
        let e = shard(3, 2, 0).unwrap_err().to_string();
        assert!(e.contains("batch_scans = 3") && e.contains("2 ranks"), "{e}");
        assert!(shard(2, 2, 2).is_err());
        assert_eq!(sample_index(0, 0, 1), 0);
        assert_eq!(sample_index(5, 0, 1), 5);
        assert_eq!(sample_index(5, 1, 2), 11);
    }

    #[test]
    fn buckets_partition_the_vector() {
        for (n, r) in [(10, 3), (2, 4), (0, 2), (7, 1)] {
            let b: Vec<_> = (0..r).map(|j| bucket(n, r, j)).collect();
            assert_eq!(b[0].start, 0);
            assert_eq!(b[r - 1].end, n);
            assert!(b.windows(2).all(|w| w[0].end == w[1].start));
        }
    }

    #[test]
    fn the_fold_is_left_to_right() {
        // 1e8 + 1 - 1e8: left to right in f32 loses the 1 in the first addition; any other order keeps it.
        let (a, b, c) = ([1e8f32], [1.0f32], [-1e8f32]);
        let mut out = [0.0f32];
        sum_in_rank_order(&[&a, &b, &c], &mut out);
        assert_eq!(out[0], 0.0);
        sum_in_rank_order(&[&a, &c, &b], &mut out);
        assert_eq!(out[0], 1.0);
        let mut v = vec![3.0f32, -0.0];
        SingleProcess.sum_in_rank_order(&mut v).unwrap();
        assert_eq!(v, [3.0, -0.0]);
        assert_eq!(SingleProcess.share_from_rank0(b"x").unwrap(), b"x");
    }
}

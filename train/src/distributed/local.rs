//! Ranks as threads of one process: the [`GradSync`] protocol without MPI, so that the data-parallel
//! step (sharding, the status exchange, the rank-order sum) is tested by a plain `cargo test`.
//!
//! Each collective call posts the rank's contribution on a shared board, waits for all ranks, reads the
//! board, and waits again before the board is reused.

use super::{bucket, sum_in_rank_order, GradSync, SyncError};
use std::sync::{Arc, Barrier, Mutex};

#[derive(Debug)]
struct Board {
    floats: Mutex<Vec<Vec<f32>>>,
    bytes: Mutex<Vec<Vec<u8>>>,
    barrier: Barrier,
}

/// One rank of a group made by [`LocalRanks::group`]; move each into its own thread.
#[derive(Debug)]
pub struct LocalRanks {
    rank: usize,
    ranks: usize,
    board: Arc<Board>,
}

impl LocalRanks {
    /// `ranks` connected ranks, rank `i` at index `i`.
    pub fn group(ranks: usize) -> Vec<LocalRanks> {
        let board = Arc::new(Board {
            floats: Mutex::new(vec![Vec::new(); ranks]),
            bytes: Mutex::new(vec![Vec::new(); ranks]),
            barrier: Barrier::new(ranks),
        });
        (0..ranks).map(|rank| LocalRanks { rank, ranks, board: board.clone() }).collect()
    }

    fn poisoned<T>(_: T) -> SyncError {
        SyncError("a local rank panicked while holding the board".into())
    }
}

impl GradSync for LocalRanks {
    fn rank(&self) -> usize {
        self.rank
    }

    fn ranks(&self) -> usize {
        self.ranks
    }

    fn sum_in_rank_order(&self, values: &mut [f32]) -> Result<(), SyncError> {
        self.board.floats.lock().map_err(Self::poisoned)?[self.rank] = values.to_vec();
        self.board.barrier.wait();
        {
            let all = self.board.floats.lock().map_err(Self::poisoned)?;
            if let Some(r) = all.iter().position(|v| v.len() != values.len()) {
                return Err(SyncError(format!(
                    "rank {r} sent {} values, rank {} {}",
                    all[r].len(),
                    self.rank,
                    values.len()
                )));
            }
            // Bucket by bucket, as the MPI implementation does: the fold per element is the same.
            for j in 0..self.ranks {
                let b = bucket(values.len(), self.ranks, j);
                let parts: Vec<&[f32]> = all.iter().map(|v| &v[b.clone()]).collect();
                sum_in_rank_order(&parts, &mut values[b]);
            }
        }
        self.board.barrier.wait();
        Ok(())
    }

    fn all_gather_bytes(&self, local: &[u8]) -> Result<Vec<Vec<u8>>, SyncError> {
        self.board.bytes.lock().map_err(Self::poisoned)?[self.rank] = local.to_vec();
        self.board.barrier.wait();
        let all = self.board.bytes.lock().map_err(Self::poisoned)?.clone();
        self.board.barrier.wait();
        Ok(all)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_threads_sum_in_rank_order_and_gather() {
        let ranks = LocalRanks::group(3);
        let results: Vec<(Vec<f32>, Vec<Vec<u8>>)> = std::thread::scope(|s| {
            let handles: Vec<_> = ranks
                .iter()
                .map(|r| {
                    s.spawn(move || {
                        // Rank 0 holds 1e8, rank 1 holds 1, rank 2 holds -1e8: the rank-order fold gives 0.
                        let mine = [1e8f32, 1.0, -1e8][r.rank()];
                        let mut v = vec![mine, r.rank() as f32, 2.0];
                        r.sum_in_rank_order(&mut v).unwrap();
                        let g = r.all_gather_bytes(&[r.rank() as u8; 2]).unwrap();
                        (v, g)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (v, g) in &results {
            assert_eq!(v, &[0.0, 3.0, 6.0]);
            assert_eq!(g, &[vec![0, 0], vec![1, 1], vec![2, 2]]);
        }
    }
}

//! Rehearsal: the training samples of a fine-tune drawn from two pools, the run's own scans and scans of the
//! built-in synthetic dataset, so that a network fine-tuned on a few real scans keeps what it learned in
//! the simulator. Which pool sample `i` comes from is a pure function of `i` and `rehearsal.share` (so a
//! resumed run sees the same data): the simulator's when `floor((i + 1) share) > floor(i share)`. Each pool
//! has its own sample counter, so its samples are those of a run on that pool alone, and the simulator's
//! draws (scan order, augmentation) come from a seed of their own.

use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::error::Result;
use crate::network::TrainNetwork;
use crate::validate::spread;
use kitti::ScanRef;

/// Mixed into the run's seed for the simulator pool's draws.
const REHEARSAL_SEED: u64 = 0x5E4E_A25A;

/// Which pool a sample comes from, with its index among that pool's samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pool {
    /// The run's own training scans.
    Own(u64),
    /// The simulator scans.
    Rehearsal(u64),
}

/// The pool of sample `index` when a fraction `share` of the samples are the simulator's.
pub(crate) fn pool_of(index: u64, share: f64) -> Pool {
    let before = |i: u64| (i as f64 * share).floor() as u64;
    let (here, next) = (before(index), before(index + 1));
    if next > here {
        Pool::Rehearsal(here)
    } else {
        Pool::Own(index - here)
    }
}

/// The two pools of a run's training samples and the configs their samples are drawn with.
#[derive(Clone, Debug)]
pub(crate) struct TrainPools {
    own: Vec<ScanRef>,
    rehearsal: Vec<ScanRef>,
    cfg: TrainConfig,
    rehearsal_cfg: TrainConfig,
}

impl TrainPools {
    /// The pools of `cfg`'s run: its `own` training scans and the simulator's `rehearsal` scans (unused
    /// when `rehearsal.share` is 0).
    pub(crate) fn new(own: &[ScanRef], rehearsal: &[ScanRef], cfg: &TrainConfig) -> TrainPools {
        let mut rehearsal_cfg = cfg.clone();
        rehearsal_cfg.run.seed = sim::mix_seed(cfg.run.seed, REHEARSAL_SEED);
        TrainPools { own: own.to_vec(), rehearsal: rehearsal.to_vec(), cfg: cfg.clone(), rehearsal_cfg }
    }

    /// `share` of the simulator pool, or 0 without simulator scans.
    fn simulator_share(&self, share: f64) -> f64 {
        if self.rehearsal.is_empty() {
            0.0
        } else {
            share
        }
    }

    /// The training sample of sample index `index`.
    pub(crate) fn sample<M: TrainNetwork>(&self, stats: &DatasetStats, index: u64) -> Result<M::Sample> {
        match pool_of(index, self.simulator_share(self.cfg.rehearsal.share)) {
            Pool::Own(i) => M::train_sample(&self.own, &self.cfg, stats, i),
            Pool::Rehearsal(i) => M::train_sample(&self.rehearsal, &self.rehearsal_cfg, stats, i),
        }
    }

    /// The `n` scans the batch-norm statistics are re-estimated on (none when `n` is 0): without rehearsal
    /// up to `n` own scans spread over the split; with it the pools in the proportion of
    /// `rehearsal.calibration_share` (by default the samples'), a pool's scans repeated when it has fewer
    /// than its part.
    pub(crate) fn calibration(&self, n: usize) -> Vec<ScanRef> {
        let share = self.simulator_share(self.cfg.rehearsal.calibration_share());
        if n == 0 || share == 0.0 {
            return if n == 0 { Vec::new() } else { spread(&self.own, n) };
        }
        let from_rehearsal = ((n as f64 * share).round() as usize).min(n);
        let cycle = |scans: &[ScanRef], k: usize| -> Vec<ScanRef> {
            (0..k).map(|i| scans[i * scans.len() / k].clone()).collect()
        };
        let mut out = cycle(&self.own, n - from_rehearsal);
        out.extend(cycle(&self.rehearsal, from_rehearsal));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_share_of_the_samples_comes_from_the_simulator_each_pool_counted_on_its_own() {
        let pools: Vec<Pool> = (0..6).map(|i| pool_of(i, 0.5)).collect();
        use Pool::{Own, Rehearsal};
        assert_eq!(pools, [Own(0), Rehearsal(0), Own(1), Rehearsal(1), Own(2), Rehearsal(2)]);
        assert!((0..50).all(|i| pool_of(i, 0.0) == Own(i)));
        for share in [0.25, 0.5, 0.75] {
            let n = (0..400).filter(|&i| matches!(pool_of(i, share), Rehearsal(_))).count();
            assert_eq!(n as f64, 400.0 * share, "share {share}");
            // Each pool's indices run 0, 1, 2, ... without gaps.
            let (mut own, mut reh) = (0, 0);
            for i in 0..400 {
                match pool_of(i, share) {
                    Own(k) => (assert_eq!(k, own), own += 1),
                    Rehearsal(k) => (assert_eq!(k, reh), reh += 1),
                };
            }
        }
    }

    fn scans(sequence: u32, n: u32) -> Vec<ScanRef> {
        (0..n)
            .map(|frame| ScanRef {
                sequence,
                frame,
                velodyne: format!("{sequence}/{frame}.bin").into(),
                labels: format!("{sequence}/{frame}.label").into(),
            })
            .collect()
    }

    #[test]
    fn calibration_mixes_the_pools_in_the_samples_proportion() {
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        let (own, sim) = (scans(0, 2), scans(8, 40));
        let plain = TrainPools::new(&own, &sim, &cfg);
        assert_eq!(plain.calibration(16), own, "without rehearsal: the own scans, at most once each");
        assert!(plain.calibration(0).is_empty());
        cfg.rehearsal.share = 0.5;
        // A config without `calibration_share` (saved before it) recalibrates in the samples' share.
        cfg.rehearsal.calibration_share = None;
        let mixed = TrainPools::new(&own, &sim, &cfg);
        let c = mixed.calibration(16);
        let count = |seq: u32, frame: u32| c.iter().filter(|s| (s.sequence, s.frame) == (seq, frame)).count();
        assert_eq!((c.len(), count(0, 0), count(0, 1)), (16, 4, 4), "the 2 own scans fill half, 4 times each");
        assert_eq!(c.iter().filter(|s| s.sequence == 8).count(), 8);
        assert!(mixed.calibration(0).is_empty());
        // The recalibration's own share: 0.35 of 16 rounds to 6 simulator scans, the 2 own scans fill 10.
        cfg.rehearsal.calibration_share = Some(0.35);
        let c = TrainPools::new(&own, &sim, &cfg).calibration(16);
        let count = |seq: u32, frame: u32| c.iter().filter(|s| (s.sequence, s.frame) == (seq, frame)).count();
        assert_eq!((c.len(), count(0, 0), count(0, 1)), (16, 5, 5));
        assert_eq!(c.iter().filter(|s| s.sequence == 8).count(), 6);
        cfg.rehearsal.calibration_share = Some(1.0);
        assert!(TrainPools::new(&own, &sim, &cfg).calibration(16).iter().all(|s| s.sequence == 8));
        assert_eq!(TrainPools::new(&own, &[], &cfg).calibration(16), own, "no simulator scans: no rehearsal");
    }
}

//! The sample of each training step, and the background thread that prepares the next ones.
//!
//! A step's sample is a pure function of (seed, step): the scan is the `step % n`-th of a permutation of
//! the training scans drawn for epoch `step / n`, and the point subset and augmentation come from a
//! generator seeded by (seed, step). A resumed run therefore sees exactly the data of an uninterrupted one,
//! and no generator state needs saving beyond the step.

use crate::error::{Result, TrainError};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;

/// The generator of the data pipeline's draws (subset and augmentation), seeded per step.
pub type DataRng = rand_chacha::ChaCha8Rng;

/// Independent seeds for (seed, step) and (seed, epoch) pairs (SplitMix64 of the two words).
pub fn step_seed(seed: u64, step: u64) -> u64 {
    sim::mix_seed(seed, step)
}

/// Index of the training scan used at `step` (0-based) among `n` scans: every epoch of `n` steps visits
/// each scan once, in an order drawn for that epoch.
pub fn scan_for_step(seed: u64, step: u64, n: usize) -> usize {
    let epoch = step / n as u64;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut DataRng::seed_from_u64(step_seed(seed ^ 0x5CA9_0DE7, epoch)));
    order[(step % n as u64) as usize]
}

/// Prepares the samples of a sequence of sample indices (the steps `first..last` with one scan per step;
/// see `distributed::sample_index` for batches) in a background thread, a few ahead.
pub struct Loader<S: Send + 'static> {
    rx: Option<Receiver<(u64, Result<S>)>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
    expected: Box<dyn Iterator<Item = u64> + Send>,
}

impl<S: Send + 'static> Loader<S> {
    /// Starts the thread that makes `make(i)` for each index `i` of `steps`, up to `ahead` samples ahead,
    /// inside `pool` when given.
    pub fn from_fn<I, F>(make: F, ahead: usize, steps: I, pool: Option<Arc<rayon::ThreadPool>>) -> Loader<S>
    where
        I: Iterator<Item = u64> + Clone + Send + 'static,
        F: Fn(u64) -> Result<S> + Send + Sync + 'static,
    {
        let (tx, rx) = sync_channel(ahead.saturating_sub(1));
        let stop = Arc::new(AtomicBool::new(false));
        let stop_t = stop.clone();
        let expected = Box::new(steps.clone());
        let handle = std::thread::Builder::new()
            .name("panoster-loader".into())
            .spawn(move || {
                for step in steps {
                    if stop_t.load(Ordering::Relaxed) {
                        return;
                    }
                    let sample = match &pool {
                        Some(p) => p.install(|| make(step)),
                        None => make(step),
                    };
                    let failed = sample.is_err();
                    if tx.send((step, sample)).is_err() || failed {
                        return;
                    }
                }
            })
            .ok();
        Loader { rx: Some(rx), stop, handle, expected }
    }

    /// The next sample (blocks until it is ready).
    pub fn next_sample(&mut self) -> Result<S> {
        let rx = self.rx.as_ref().ok_or_else(|| TrainError::invalid("loader", "stopped"))?;
        let Some(want) = self.expected.next() else {
            return Err(TrainError::invalid("loader", "no more samples planned"));
        };
        let (step, sample) = rx.recv().map_err(|_| {
            TrainError::invalid(
                "loader",
                format!("the background thread stopped before sample {want} (no more steps planned?)"),
            )
        })?;
        if step != want {
            return Err(TrainError::invalid("loader", format!("got sample {step}, expected {want}")));
        }
        sample
    }
}

impl<S: Send + 'static> Drop for Loader<S> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Dropping the receiver unblocks a send in progress; then the thread sees `stop` and ends.
        drop(self.rx.take());
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_epoch_visits_every_scan_once() {
        for n in [1usize, 3, 10] {
            for epoch in 0..4u64 {
                let mut seen: Vec<usize> = (0..n as u64).map(|i| scan_for_step(7, epoch * n as u64 + i, n)).collect();
                seen.sort_unstable();
                assert_eq!(seen, (0..n).collect::<Vec<_>>());
            }
        }
        let a: Vec<usize> = (0..10).map(|s| scan_for_step(7, s, 10)).collect();
        let b: Vec<usize> = (10..20).map(|s| scan_for_step(7, s, 10)).collect();
        assert_ne!(a, b, "epochs are shuffled differently");
        assert_ne!(step_seed(1, 2), step_seed(1, 3));
    }
}

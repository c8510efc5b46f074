//! The sample of each training step, and the background thread that prepares the next ones.
//!
//! A step's sample is a pure function of (seed, step): the scan is the `step % n`-th of a permutation of
//! the training scans drawn for epoch `step / n`, and the point subset and augmentation come from a
//! generator seeded by (seed, step). A resumed run therefore sees exactly the data of an uninterrupted one,
//! and no generator state needs saving beyond the step.

use super::prepare::{cap_points, subsample_scan};
use super::sample::{build_sample, DataRng, Sample};
use super::source::{read_raw, RawScan};
use crate::config::TrainConfig;
use crate::error::{Context, Result, TrainError};
use kitti::ScanRef;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;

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

/// The training sample of `step`: its scan cropped, subsampled, capped and augmented, with its geometry
/// (the pyramid, ready for the forward pass) built here in the loader thread.
pub fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, pyramid: &ops::PyramidConfig, step: u64) -> Result<Sample> {
    let s = &scans[scan_for_step(cfg.run.seed, step, scans.len())];
    let mut rng = DataRng::seed_from_u64(step_seed(cfg.run.seed, step));
    let raw = read_raw(s, true)?;
    let mut p = subsample_scan(&raw, cfg.data.crop_radius, cfg.model.first_dl, &s.velodyne.display().to_string())?;
    cap_points(&mut p, cfg.data.max_points, &mut rng);
    build_sample(p, (s.sequence, s.frame), cfg.data.features, Some((&cfg.augment, &mut rng)), pyramid)
        .with_context(|| s.velodyne.display().to_string())
}

/// The sample of a whole scan for validation or inference (no cap, no augmentation), with the raw scan
/// it came from (labels read when `with_labels`).
pub fn eval_sample(
    s: &ScanRef,
    cfg: &TrainConfig,
    pyramid: &ops::PyramidConfig,
    with_labels: bool,
) -> Result<(Sample, RawScan)> {
    let raw = read_raw(s, with_labels)?;
    let p = subsample_scan(&raw, cfg.data.crop_radius, cfg.model.first_dl, &s.velodyne.display().to_string())?;
    let sample = build_sample(p, (s.sequence, s.frame), cfg.data.features, None, pyramid)
        .with_context(|| s.velodyne.display().to_string())?;
    Ok((sample, raw))
}

/// Prepares the samples of a sequence of sample indices (the steps `first..last` with one scan per step;
/// see `distributed::sample_index` for batches) in a background thread, a few ahead.
pub struct Loader<S: Send + 'static = Sample> {
    rx: Option<Receiver<(u64, Result<S>)>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
    expected: Box<dyn Iterator<Item = u64> + Send>,
}

impl Loader<Sample> {
    /// PanosterK's loader: [`train_sample`] of each index, `max(prefetch, batch_scans)` ahead. Work runs
    /// inside `pool` when given (so `--threads` bounds it too).
    pub fn spawn<I>(
        scans: Arc<Vec<ScanRef>>,
        cfg: Arc<TrainConfig>,
        pyramid: ops::PyramidConfig,
        steps: I,
        pool: Option<Arc<rayon::ThreadPool>>,
    ) -> Loader
    where
        I: Iterator<Item = u64> + Clone + Send + 'static,
    {
        let ahead = cfg.data.prefetch.max(cfg.optim.batch_scans);
        Loader::from_fn(move |i| train_sample(&scans, &cfg, &pyramid, i), ahead, steps, pool)
    }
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

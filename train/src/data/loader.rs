//! The sample of each training step, and the loader that prepares the next ones in the background.
//!
//! A step's sample is a pure function of (seed, step): the scan is the `step % n`-th of a permutation of
//! the training scans drawn for epoch `step / n`, and the point subset and augmentation come from a
//! generator seeded by (seed, step). A resumed run therefore sees exactly the data of an uninterrupted one,
//! and no generator state needs saving beyond the step.

use crate::error::{Result, TrainError};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::Arc;
use std::time::Duration;

/// The generator of the data pipeline's draws (subset and augmentation), seeded per step.
pub(crate) type DataRng = rand_chacha::ChaCha8Rng;

/// Independent seeds for (seed, step) and (seed, epoch) pairs (SplitMix64 of the two words).
pub(crate) fn step_seed(seed: u64, step: u64) -> u64 {
    sim::mix_seed(seed, step)
}

/// Index of the training scan used at `step` (0-based) among `n` scans: every epoch of `n` steps visits
/// each scan once, in an order drawn for that epoch.
pub(crate) fn scan_for_step(seed: u64, step: u64, n: usize) -> usize {
    let epoch = step / n as u64;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut DataRng::seed_from_u64(step_seed(seed ^ 0x5CA9_0DE7, epoch)));
    order[(step % n as u64) as usize]
}

/// Prepares the samples of a sequence of sample indices (the steps `first..last` with one scan per step;
/// see `distributed::sample_index` for batches), a few ahead, as jobs of the current rayon pool.
///
/// The loop that takes the samples runs in the same pool (the command installs it once), so waiting for
/// a sample must not hold a worker the sample's job needs: with one thread that would deadlock. A wait
/// therefore runs the pool's pending jobs (`rayon::yield_now`) until the sample is there, and a worker
/// never blocks on the loader.
pub struct Loader<S: Send + 'static> {
    make: Arc<dyn Fn(u64) -> Result<S> + Send + Sync>,
    /// The indices not yet started, in order.
    planned: Box<dyn Iterator<Item = u64> + Send>,
    /// How many samples are made or being made beyond the one taken.
    ahead: usize,
    /// The number of the next job started and of the next sample taken (jobs are numbered in order).
    started: u64,
    taken: u64,
    /// Samples done but not yet taken, by job number (jobs may finish out of order).
    ready: BTreeMap<u64, Result<S>>,
    tx: Sender<(u64, Option<Result<S>>)>,
    rx: Receiver<(u64, Option<Result<S>>)>,
    /// Set when the loader is dropped: jobs not yet begun then make nothing.
    stop: Arc<AtomicBool>,
    /// Jobs started whose message has not arrived.
    in_flight: usize,
}

impl<S: Send + 'static> Loader<S> {
    /// Starts making `make(i)` for each index `i` of `steps`, up to `ahead` samples ahead (at least one).
    pub fn from_fn<I, F>(make: F, ahead: usize, steps: I) -> Loader<S>
    where
        I: Iterator<Item = u64> + Send + 'static,
        F: Fn(u64) -> Result<S> + Send + Sync + 'static,
    {
        let (tx, rx) = channel();
        let mut loader = Loader {
            make: Arc::new(make),
            planned: Box::new(steps),
            ahead: ahead.max(1),
            started: 0,
            taken: 0,
            ready: BTreeMap::new(),
            tx,
            rx,
            stop: Arc::new(AtomicBool::new(false)),
            in_flight: 0,
        };
        loader.fill();
        loader
    }

    /// Starts jobs until `ahead` samples are made or being made.
    fn fill(&mut self) {
        while self.started - self.taken < self.ahead as u64 {
            let Some(index) = self.planned.next() else { return };
            let (job, make, tx, stop) = (self.started, self.make.clone(), self.tx.clone(), self.stop.clone());
            self.started += 1;
            self.in_flight += 1;
            rayon::spawn_fifo(move || {
                let sample = (!stop.load(Ordering::Relaxed)).then(|| {
                    std::panic::catch_unwind(AssertUnwindSafe(|| make(index))).unwrap_or_else(|_| {
                        Err(TrainError::invalid("loader", format!("preparing sample {index} panicked")))
                    })
                });
                // The receiver is gone only once the loader is dropped, when nobody wants the sample.
                let _ = tx.send((job, sample));
            });
        }
    }

    /// Waits for the message of a job, running the pool's pending jobs meanwhile (see [`Loader`]).
    fn receive(&mut self) {
        loop {
            match self.rx.try_recv() {
                Ok((job, sample)) => {
                    self.in_flight -= 1;
                    if let Some(s) = sample {
                        self.ready.insert(job, s);
                    }
                    return;
                }
                Err(TryRecvError::Disconnected) => return,
                Err(TryRecvError::Empty) => {}
            }
            if rayon::yield_now() != Some(rayon::Yield::Executed) {
                // Nothing to run here: the sample is being made on another thread.
                if let Ok((job, sample)) = self.rx.recv_timeout(Duration::from_millis(1)) {
                    self.in_flight -= 1;
                    if let Some(s) = sample {
                        self.ready.insert(job, s);
                    }
                    return;
                }
            }
        }
    }

    /// The next sample (waits until it is ready).
    pub fn next_sample(&mut self) -> Result<S> {
        self.fill();
        if self.taken == self.started {
            return Err(TrainError::invalid("loader", "no more samples planned"));
        }
        let job = self.taken;
        while !self.ready.contains_key(&job) {
            if self.in_flight == 0 {
                return Err(TrainError::invalid("loader", format!("sample {job} was never made")));
            }
            self.receive();
        }
        self.taken += 1;
        // The next samples are made while the caller trains on this one.
        self.fill();
        self.ready.remove(&job).unwrap_or_else(|| Err(TrainError::invalid("loader", "lost a sample")))
    }
}

impl<S: Send + 'static> Drop for Loader<S> {
    /// Waits for the jobs started, which make nothing more once `stop` is set, so that no sample is being
    /// made for a loader that is gone.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        while self.in_flight > 0 {
            self.receive();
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

    /// The samples a loop in a pool of `threads` takes from a loader of `indices`, `ahead` ahead, whose
    /// samples take `delay(i)` to make; fails the test instead of hanging should the loop deadlock.
    fn taken_in_pool(threads: usize, ahead: usize, indices: Vec<u64>, delay: fn(u64) -> u64) -> Vec<Result<u64>> {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let n = indices.len();
            let got: Vec<Result<u64>> = pool.install(|| {
                let make = move |i: u64| {
                    std::thread::sleep(Duration::from_millis(delay(i)));
                    if i == 99 {
                        panic!("a bug in the sample code");
                    }
                    Ok(i * 10)
                };
                let mut loader = Loader::from_fn(make, ahead, indices.into_iter());
                (0..n).map(|_| loader.next_sample()).collect()
            });
            let _ = tx.send(got);
        });
        rx.recv_timeout(Duration::from_secs(60)).expect("the loop and the loader deadlocked")
    }

    #[test]
    fn a_loop_inside_a_one_thread_pool_gets_every_sample_in_order() {
        let got: Vec<u64> = taken_in_pool(1, 2, (5..12).collect(), |_| 1).into_iter().map(|r| r.unwrap()).collect();
        assert_eq!(got, (5..12).map(|i| i * 10).collect::<Vec<_>>());
    }

    #[test]
    fn samples_that_finish_out_of_order_are_taken_in_order() {
        // Early samples are slow, later ones fast: with 3 threads and 4 ahead they finish out of order.
        let got: Vec<u64> =
            taken_in_pool(3, 4, (0..12).collect(), |i| 12 - i).into_iter().map(|r| r.unwrap()).collect();
        assert_eq!(got, (0..12).map(|i| i * 10).collect::<Vec<_>>());
    }

    #[test]
    fn a_sample_that_panics_is_an_error_naming_it_and_the_rest_still_come() {
        let got = taken_in_pool(2, 2, vec![1, 99, 3], |_| 1);
        assert_eq!(got[0].as_ref().unwrap(), &10);
        let e = got[1].as_ref().unwrap_err().to_string();
        assert!(e.contains("sample 99") && e.contains("panicked"), "{e}");
        assert_eq!(got[2].as_ref().unwrap(), &30);
    }

    #[test]
    fn dropping_a_loader_waits_for_its_jobs_and_a_loader_runs_outside_any_pool() {
        let mut loader = Loader::from_fn(Ok, 3, 0..100);
        assert_eq!(loader.next_sample().unwrap(), 0);
        drop(loader);
        let mut loader = Loader::from_fn(Ok, 1, 0..2);
        assert_eq!((loader.next_sample().unwrap(), loader.next_sample().unwrap()), (0, 1));
        assert!(loader.next_sample().unwrap_err().to_string().contains("no more samples planned"));
    }
}

//! Where a training step's time goes: forward, losses, backward, optimiser, for the breakdown of
//! `panoster bench train-step-*`. Kept per thread (a step runs on the thread that calls it) and read with
//! [`take`], so the step's own types and logs are unchanged; four clock reads a scan cost nothing next to
//! the step.

use std::cell::Cell;
use std::time::Instant;

/// Seconds of each phase since the last [`take`] on this thread.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// The network's forward (on the tape).
    pub forward_s: f64,
    /// The Panoster losses and their finiteness check.
    pub losses_s: f64,
    /// The tape's backward and the gradients' extraction and finiteness check.
    pub backward_s: f64,
    /// Averaging the batch, clipping, the optimiser update and the batch-norm statistics.
    pub optimiser_s: f64,
}

/// One phase of a step.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Phase {
    Forward,
    Losses,
    Backward,
    Optimiser,
}

thread_local! {
    static TIMES: Cell<PhaseTimes> = Cell::new(PhaseTimes::default());
}

/// Adds the time since `*since` to `phase` and restarts `*since`.
pub(crate) fn lap(phase: Phase, since: &mut Instant) {
    let now = Instant::now();
    let s = (now - *since).as_secs_f64();
    *since = now;
    TIMES.with(|t| {
        let mut v = t.get();
        match phase {
            Phase::Forward => v.forward_s += s,
            Phase::Losses => v.losses_s += s,
            Phase::Backward => v.backward_s += s,
            Phase::Optimiser => v.optimiser_s += s,
        }
        t.set(v);
    });
}

/// This thread's phase times since the last call, and a fresh count.
pub fn take() -> PhaseTimes {
    TIMES.with(|t| t.replace(PhaseTimes::default()))
}

//! Per-op time of the tape, for finding where a step goes: off by default and one relaxed load per op when
//! off. When on ([`set_enabled`]), each op is charged the time since the previous op on this thread (its
//! forward, plus the glue before it; ops without a tape too, so an inference forward has a profile), and
//! each backward closure its own run time plus the accumulation of its input gradients. [`section`] times a
//! named part of an op. [`take`] returns the totals and starts a new count.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

static ENABLED: AtomicBool = AtomicBool::new(false);

/// Seconds and calls of one op.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OpTime {
    /// Calls (forward records, or backward runs).
    pub calls: u64,
    /// Seconds.
    pub seconds: f64,
}

/// Per-op totals since the last [`take`].
#[derive(Clone, Debug, Default)]
pub struct OpProfile {
    /// Forward time by op name (time since the previous record).
    pub forward: HashMap<&'static str, OpTime>,
    /// Backward time by op name (the backward closure and the gradient accumulation).
    pub backward: HashMap<&'static str, OpTime>,
    /// Time of named parts inside ops ([`section`], e.g. `linear dW`), also counted in their op's time.
    pub sections: HashMap<&'static str, OpTime>,
}

struct Counter {
    profile: OpProfile,
    last_record: Option<Instant>,
    /// A backward closure is running: ops it calls without a tape (a rebuilt input) are its time, not a
    /// forward's.
    in_backward: bool,
}

thread_local! {
    static COUNTER: RefCell<Counter> = RefCell::new(Counter { profile: OpProfile::default(), last_record: None, in_backward: false });
}

/// Turns the per-op timer on or off (process-wide; counts are per thread).
pub fn set_enabled(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// True when the per-op timer is on.
pub fn enabled() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// This thread's totals since the last call; the forward clock restarts now.
pub fn take() -> OpProfile {
    COUNTER.with(|c| {
        let mut c = c.borrow_mut();
        c.last_record = Some(Instant::now());
        std::mem::take(&mut c.profile)
    })
}

fn add(map: &mut HashMap<&'static str, OpTime>, op: &'static str, seconds: f64) {
    let e = map.entry(op).or_default();
    e.calls += 1;
    e.seconds += seconds;
}

/// Charges `op` the time since the previous record (called by `record_with` when the timer is on).
pub(crate) fn forward_recorded(op: &'static str) {
    let now = Instant::now();
    COUNTER.with(|c| {
        let mut c = c.borrow_mut();
        if c.in_backward {
            return;
        }
        if let Some(last) = c.last_record.replace(now) {
            add(&mut c.profile.forward, op, (now - last).as_secs_f64());
        }
    });
}

/// When the timer is on: the start of a backward closure, for [`backward_ran`].
pub(crate) fn backward_started() -> Option<Instant> {
    if !enabled() {
        return None;
    }
    COUNTER.with(|c| c.borrow_mut().in_backward = true);
    Some(Instant::now())
}

/// Charges `op`'s backward the time since `start`; the forward clock restarts, so the first op of the
/// next forward is not charged this backward.
pub(crate) fn backward_ran(op: &'static str, start: Instant) {
    let now = Instant::now();
    COUNTER.with(|c| {
        let mut c = c.borrow_mut();
        add(&mut c.profile.backward, op, (now - start).as_secs_f64());
        c.last_record = Some(now);
        c.in_backward = false;
    });
}

/// Runs `f`, charging its time to the section `name` when the timer is on (a part of an op: `linear dW`).
pub fn section<R>(name: &'static str, f: impl FnOnce() -> R) -> R {
    if !enabled() {
        return f();
    }
    let start = Instant::now();
    let r = f();
    let s = start.elapsed().as_secs_f64();
    COUNTER.with(|c| add(&mut c.borrow_mut().profile.sections, name, s));
    r
}

#[cfg(test)]
mod tests {
    use crate::{Tape, Tensor};
    use std::sync::Mutex;

    /// The timer's switch is process-wide: one test at a time turns it on and off.
    static SWITCH: Mutex<()> = Mutex::new(());

    #[test]
    fn counts_each_op_forward_and_backward_when_on() {
        let _one = SWITCH.lock().unwrap();
        super::set_enabled(true);
        super::take();
        let tape = Tape::<f64>::new();
        let x = tape.leaf(Tensor::ones(&[3]));
        let y = x.mul(&x).unwrap().sum();
        tape.backward(&y).unwrap();
        let p = super::take();
        super::set_enabled(false);
        for op in ["mul", "sum"] {
            assert_eq!(p.forward.get(op).map(|t| t.calls), Some(1), "forward of {op}: {p:?}");
            assert_eq!(p.backward.get(op).map(|t| t.calls), Some(1), "backward of {op}: {p:?}");
        }
    }

    #[test]
    fn counts_ops_without_a_tape_but_not_inside_a_backward() {
        let _one = SWITCH.lock().unwrap();
        super::set_enabled(true);
        super::take();
        {
            let _g = crate::no_grad();
            let x = crate::Var::constant(Tensor::<f64>::ones(&[3]));
            x.mul(&x).unwrap().sum();
        }
        let untaped = super::take();
        // A backward closure that calls an op on constants (as a rebuilt input does).
        let tape = Tape::<f64>::new();
        let x = tape.leaf(Tensor::ones(&[3]));
        let y = crate::record("rebuilds", &[&x], Tensor::ones(&[3]), |g, _| {
            let c = crate::Var::constant(g.clone());
            vec![Some(c.exp().value().clone())]
        })
        .unwrap()
        .sum();
        tape.backward(&y).unwrap();
        let inside = super::take();
        super::set_enabled(false);
        assert_eq!(untaped.forward.get("mul").map(|t| t.calls), Some(1), "{untaped:?}");
        assert_eq!(untaped.forward.get("sum").map(|t| t.calls), Some(1), "{untaped:?}");
        assert!(!inside.forward.contains_key("exp"), "an op inside a backward is not a forward: {inside:?}");
        assert_eq!(inside.backward.get("rebuilds").map(|t| t.calls), Some(1), "{inside:?}");
    }
}

//! No-grad mode: while a [`NoGradGuard`] lives on this thread, ops record nothing on any tape.

use std::cell::Cell;

thread_local! {
    static NO_GRAD_DEPTH: Cell<u32> = const { Cell::new(0) };
}

/// Keeps no-grad mode on for the current thread until dropped (guards nest).
pub struct NoGradGuard {
    _not_send: std::marker::PhantomData<*const ()>,
}

/// Turns recording off on this thread until the returned guard is dropped. Inference runs like this:
/// no tape nodes, so no intermediate is kept alive.
pub fn no_grad() -> NoGradGuard {
    NO_GRAD_DEPTH.with(|d| d.set(d.get() + 1));
    NoGradGuard { _not_send: std::marker::PhantomData }
}

impl Drop for NoGradGuard {
    fn drop(&mut self) {
        NO_GRAD_DEPTH.with(|d| d.set(d.get() - 1));
    }
}

/// True unless a [`NoGradGuard`] is alive on this thread.
pub(crate) fn is_grad_enabled() -> bool {
    NO_GRAD_DEPTH.with(|d| d.get() == 0)
}

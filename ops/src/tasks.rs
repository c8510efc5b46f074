//! One level of parallelism: our rayon tasks are marked with `autograd::parallel::in_task`, so the GEMMs
//! they call run sequentially; called from inside someone else's task, our kernels do not split at all.
//! Work is always cut into the same fixed chunks, so results never depend on the thread count.

use autograd::parallel::is_in_task;

/// Minimum rayon split length: 1 normally, `usize::MAX` (no split: run on this thread) inside a task.
pub(crate) fn min_len() -> usize {
    if is_in_task() {
        usize::MAX
    } else {
        1
    }
}

/// `rayon::join`, or the two closures one after the other inside a task.
pub(crate) fn join<A, B, RA, RB>(a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if is_in_task() {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}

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

/// Runs `vzeroupper` on this thread (a no-op without AVX): faer's GEMM micro-kernels leave the upper halves
/// of the vector registers dirty, and until they are cleared every later legacy-SSE instruction on the
/// thread (all baseline x86-64 code: our reductions, other ops, libm) pays a transition penalty. Called at
/// the end of every task of ours that ran a GEMM; it changes no value.
#[inline]
pub(crate) fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        simd.avx._mm256_zeroupper();
    }
}

//! AVX upper-state hygiene around GEMMs.
//!
//! faer's x86 GEMM micro-kernels (behind `autograd::linalg::gemm`, also inside the `ops` KPConv kernels)
//! leave the upper halves of the vector registers dirty. Until a `vzeroupper`, every later legacy-SSE
//! instruction on that thread pays a transition penalty: measured here, the weighted cross-entropy ran
//! 0.02 s on a fresh thread and 0.40 s after one f32 GEMM (all baseline x86-64 code is SSE, glibc's `exp`
//! included). [`clear_upper_state`] runs `vzeroupper` on the calling thread and on every thread of the
//! current rayon pool; the model calls it after each op that ran GEMMs. It changes no value.

/// Clears the upper vector-register state on this thread and on all threads of the current rayon pool
/// (a no-op without AVX).
pub fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: `vzeroupper` needs AVX, detected just above; it only zeroes upper register halves,
            // which no live value of the caller occupies across this call.
            let clear = || unsafe { std::arch::x86_64::_mm256_zeroupper() };
            clear();
            rayon::broadcast(|_| clear());
        }
    }
}

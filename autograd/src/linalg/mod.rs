//! Dense GEMM on row-major slices through faer, plus our own kernels for the `A^T B` weight-gradient
//! layout (split-K over [`atb_f32`] for long reductions into small outputs, [`weight_grad_gemm`] for the
//! deep layers' large outputs), with one explicit parallelism decision and a kernel choice made from the
//! sizes only.

mod atb;
#[cfg(test)]
mod test_support;
mod tiles;
mod weight_grad;

pub use atb::atb_f32;
pub use weight_grad::weight_grad_gemm;

use crate::element::Float;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Products with fewer multiply-adds than this run sequentially (thread start-up would dominate).
pub const PARALLEL_GEMM_MIN_FMAS: usize = 1 << 21;

/// Parallelism for a GEMM: faer's rayon path when the product is large *and* the caller is not already
/// inside a parallel task of ours (parallelism at one level only; see [`crate::parallel::in_task`]),
/// sequential otherwise.
pub fn gemm_par(m: usize, n: usize, k: usize) -> bool {
    m.saturating_mul(n).saturating_mul(k) >= PARALLEL_GEMM_MIN_FMAS && !crate::parallel::is_in_task()
}

/// Reduction length of one piece of a split-K product.
const SPLIT_K_CHUNK: usize = 8192;

/// True for products whose reduction dimension dwarfs the output (the weight gradient `A^T dY` of a
/// layer over 80,000 points): faer can only spread such a product over its few output blocks, so we
/// split the reduction instead. The decision depends on the sizes only, so the result has the same bits
/// whatever the thread count (the pieces just run one after the other on one thread).
fn use_split_k(m: usize, n: usize, k: usize) -> bool {
    k >= 4 * SPLIT_K_CHUNK && k >= 8 * m.max(n) && m.saturating_mul(n).saturating_mul(k) >= PARALLEL_GEMM_MIN_FMAS
}

/// True for the f32 weight gradients `X^T dY` that [`weight_grad_gemm`] does faster than faer: many
/// output rows (input channels) and a reduction (points) of a few thousand, too short for the split-K
/// path: the deep layers and decoder unaries of the paper network (3072 x 1024 x 9803, 1024 x 2048 x
/// 3624, 1024 x 256 x 9803: typically 1.2x faer's speed, see `docs/step-speed.md`), on CPUs with the
/// AVX-512 tiles. Decided by the sizes (and the CPU) only, never by the thread count.
fn use_weight_grad_kernel<T: Float>(m: usize, k: usize, ta: bool, tb: bool) -> bool {
    std::any::TypeId::of::<T>() == std::any::TypeId::of::<f32>()
        && ta
        && !tb
        && m >= 1024
        && (2048..16384).contains(&k)
        && tiles::has_fast_f32_tiles()
}

/// `C = alpha op(A) op(B) (+ C)` for row-major `A`, `B`, `C`; see [`Float::gemm`] for the argument meaning.
///
/// Panics on slice lengths that do not match the sizes: callers (the ops) check shapes first and report
/// them as errors.
#[allow(clippy::too_many_arguments)]
pub fn gemm<T: Float>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    ta: bool,
    b: &[T],
    tb: bool,
    c: &mut [T],
    alpha: T,
    accumulate: bool,
) {
    #[cfg(feature = "cuda")]
    if crate::device::current() == crate::device::Device::Cuda
        && m.saturating_mul(n).saturating_mul(k) >= PARALLEL_GEMM_MIN_FMAS
        && !crate::parallel::is_in_task()
    {
        match T::cuda_gemm(m, n, k, a, ta, b, tb, c, alpha, accumulate) {
            Ok(()) => return,
            Err(e) => warn_cuda_fallback(&e),
        }
    }
    if use_weight_grad_kernel::<T>(m, k, ta, tb) {
        return weight_grad_gemm(m, n, k, a, b, c, alpha, accumulate, gemm_par(m, n, k));
    }
    if use_split_k(m, n, k) {
        return split_k_gemm(m, n, k, a, ta, b, tb, c, alpha, accumulate);
    }
    T::gemm(m, n, k, a, ta, b, tb, c, alpha, accumulate, gemm_par(m, n, k))
}

/// GPU GEMMs that failed and were rerun on the CPU in this process.
#[cfg(feature = "cuda")]
static CUDA_FALLBACKS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Number of GPU GEMMs that failed and ran on the CPU instead, since the process started.
#[cfg(feature = "cuda")]
pub fn cuda_fallback_count() -> u64 {
    CUDA_FALLBACKS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Reports every failed GPU GEMM with the running count; the product then runs on the CPU (exactly:
/// `cuda::gemm` leaves an accumulated C untouched when it fails).
#[cfg(feature = "cuda")]
fn warn_cuda_fallback(e: &crate::Error) {
    let n = CUDA_FALLBACKS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
    eprintln!("warning: cuBLAS GEMM failed ({e}); ran it on the CPU instead (GPU fallback #{n} in this run)");
}

/// Split-K GEMM: the reduction is cut into fixed pieces of [`SPLIT_K_CHUNK`] (independent of the thread
/// count), each piece is a sequential GEMM in a rayon task, and the partial products are added in piece
/// order, so the result is bit-identical whatever the number of threads.
#[allow(clippy::too_many_arguments)]
fn split_k_gemm<T: Float>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    ta: bool,
    b: &[T],
    tb: bool,
    c: &mut [T],
    alpha: T,
    accumulate: bool,
) {
    use rayon::prelude::*;
    let pieces = k.div_ceil(SPLIT_K_CHUNK);
    let piece = |p: usize| {
        let (p0, p1) = (p * SPLIT_K_CHUNK, ((p + 1) * SPLIT_K_CHUNK).min(k));
        // A piece of op(A) is columns p0..p1 of op(A): contiguous rows of A when A is stored
        // transposed, a strided block otherwise (packed here; cheap next to the product).
        let a_piece: std::borrow::Cow<[T]> = if ta {
            a[p0 * m..p1 * m].into()
        } else {
            (0..m).flat_map(|i| a[i * k + p0..i * k + p1].iter().copied()).collect::<Vec<T>>().into()
        };
        let b_piece: std::borrow::Cow<[T]> = if tb {
            (0..n).flat_map(|j| b[j * k + p0..j * k + p1].iter().copied()).collect::<Vec<T>>().into()
        } else {
            b[p0 * n..p1 * n].into()
        };
        let mut part = vec![T::ZERO; m * n];
        if ta && !tb {
            T::seq_gemm_atb(m, n, p1 - p0, &a_piece, &b_piece, alpha, &mut part);
        } else {
            T::gemm(m, n, p1 - p0, &a_piece, ta, &b_piece, tb, &mut part, alpha, false, false);
        }
        part
    };
    let partials: Vec<Vec<T>> = if crate::parallel::is_in_task() {
        (0..pieces).map(piece).collect()
    } else {
        (0..pieces).into_par_iter().map(|p| crate::parallel::in_task(|| piece(p))).collect()
    };
    if !accumulate {
        c.iter_mut().for_each(|v| *v = T::ZERO);
    }
    for part in partials {
        for (o, v) in c.iter_mut().zip(part) {
            *o += v;
        }
    }
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn faer_gemm<T>(
    m: usize,
    n: usize,
    k: usize,
    a: &[T],
    ta: bool,
    b: &[T],
    tb: bool,
    c: &mut [T],
    alpha: T,
    accumulate: bool,
    parallel: bool,
) where
    T: faer::traits::ComplexField + Copy,
{
    assert_eq!(a.len(), m * k, "gemm: A has {} elements, expected {m}x{k}", a.len());
    assert_eq!(b.len(), k * n, "gemm: B has {} elements, expected {k}x{n}", b.len());
    assert_eq!(c.len(), m * n, "gemm: C has {} elements, expected {m}x{n}", c.len());
    if m == 0 || n == 0 {
        return;
    }
    let a_ref =
        if ta { MatRef::from_row_major_slice(a, k, m).transpose() } else { MatRef::from_row_major_slice(a, m, k) };
    let b_ref =
        if tb { MatRef::from_row_major_slice(b, n, k).transpose() } else { MatRef::from_row_major_slice(b, k, n) };
    let mut c_mut = MatMut::from_row_major_slice_mut(c, m, n);
    let accum = if accumulate { Accum::Add } else { Accum::Replace };
    if k == 0 {
        if !accumulate {
            c_mut.fill(faer::traits::ComplexField::zero_impl());
        }
        return;
    }
    let par = if parallel { Par::rayon(0) } else { Par::Seq };
    matmul(c_mut, accum, a_ref, b_ref, alpha, par);
    // faer's x86 kernels return with the upper halves of the vector registers dirty; until a
    // `vzeroupper`, every later legacy-SSE instruction on that thread (plain x86-64 Rust code, libm's
    // `exp`) pays a state-transition penalty, measured at up to 25x on a cross-entropy. Clear it here,
    // and on the pool's workers when faer ran on them.
    clear_upper_state();
    if parallel {
        rayon::broadcast(|_| clear_upper_state());
    }
}

/// Executes `vzeroupper` on the calling thread when the CPU has AVX (a no-op elsewhere).
pub fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx")]
        unsafe fn zeroupper() {
            // SAFETY: only reached when the CPU reports AVX.
            std::arch::x86_64::_mm256_zeroupper()
        }
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: AVX is present.
            unsafe { zeroupper() }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f64], ta: bool, b: &[f64], tb: bool) -> Vec<f64> {
        test_support::naive(m, n, k, a, ta, b, tb, None, 1.0)
    }

    #[test]
    fn f32_weight_gradients_of_deep_layers_go_to_the_weight_grad_kernel() {
        let (m, n, k) = (1024, 5, 2048 + 3);
        assert_eq!(use_weight_grad_kernel::<f32>(m, k, true, false), tiles::has_fast_f32_tiles());
        assert!(!use_weight_grad_kernel::<f64>(m, k, true, false));
        let a: Vec<f32> = (0..k * m).map(|i| ((i as f32) * 0.618).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i as f32) * 0.377).cos()).collect();
        let mut c = vec![0f32; m * n];
        gemm(m, n, k, &a, true, &b, false, &mut c, 1.0, false);
        let mut direct = vec![0f32; m * n];
        weight_grad_gemm(m, n, k, &a, &b, &mut direct, 1.0, false, gemm_par(m, n, k));
        assert_eq!(c, direct);
        test_support::assert_close(&c, &test_support::naive(m, n, k, &a, true, &b, false, None, 1.0), 1e-4, "gemm");
    }

    #[test]
    fn split_k_matches_naive_and_is_thread_independent() {
        let (m, n, k) = (8, 8, 4 * SPLIT_K_CHUNK + 77);
        let a: Vec<f64> = (0..m * k).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let b: Vec<f64> = (0..k * n).map(|i| ((i * 13 % 7) as f64) - 3.0).collect();
        for ta in [false, true] {
            for tb in [false, true] {
                let want = naive(m, n, k, &a, ta, &b, tb);
                let run = |threads: usize| {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                    pool.install(|| {
                        assert!(use_split_k(m, n, k));
                        let mut c = vec![0.5; m * n];
                        gemm(m, n, k, &a, ta, &b, tb, &mut c, 1.0, true);
                        c
                    })
                };
                let (one, two) = (run(1), run(2));
                let plus: Vec<f64> = want.iter().map(|v| v + 0.5).collect();
                // Integer-valued inputs: every path is exact, so all must agree exactly.
                assert_eq!(one, plus, "1 thread ta={ta} tb={tb}");
                assert_eq!(two, plus, "2 threads ta={ta} tb={tb}");
            }
        }
    }

    #[test]
    fn gemm_matches_naive_for_all_transposes() {
        let (m, n, k) = (7, 5, 9);
        let a: Vec<f64> = (0..m * k).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let b: Vec<f64> = (0..k * n).map(|i| ((i * 13 % 7) as f64) - 3.0).collect();
        for ta in [false, true] {
            for tb in [false, true] {
                let want = naive(m, n, k, &a, ta, &b, tb);
                let mut c = vec![1.0; m * n];
                gemm(m, n, k, &a, ta, &b, tb, &mut c, 1.0, false);
                assert_eq!(c, want, "ta={ta} tb={tb}");
                gemm(m, n, k, &a, ta, &b, tb, &mut c, 1.0, true);
                let twice: Vec<f64> = want.iter().map(|v| 2.0 * v).collect();
                assert_eq!(c, twice, "accumulate ta={ta} tb={tb}");
            }
        }
    }
}

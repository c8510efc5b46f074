//! Dense GEMM on row-major slices. f32 products (training) run through our own blocked kernels
//! (`engine`, with AVX-512, AVX2 and portable register tiles picked by [`KernelLevel`]); every level
//! and thread count gives the same bits, because each element is one fused multiply-add chain over
//! the reduction in order. f64 products (the gradient checks) run through faer. In builds with the
//! `cuda` feature, large products can run through cuBLAS instead.

mod engine;
mod level;
mod pack;
#[cfg(test)]
mod test_support;
mod tiles;

pub use level::{init_kernel_level, kernel_level, KernelLevel, CPU_ENV};

use crate::element::Float;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::any::TypeId;

/// Products with fewer multiply-adds than this run sequentially (thread start-up would dominate).
pub(crate) const PARALLEL_GEMM_MIN_FMAS: usize = 1 << 21;

/// Parallelism for a GEMM: spread over rayon's threads when the product is large *and* the caller is
/// not already inside a parallel task of ours (parallelism at one level only; see
/// [`crate::parallel::in_task`]), sequential otherwise.
pub(crate) fn gemm_par(m: usize, n: usize, k: usize) -> bool {
    m.saturating_mul(n).saturating_mul(k) >= PARALLEL_GEMM_MIN_FMAS && !crate::parallel::is_in_task()
}

/// One operand of a product: a row-major matrix, used as stored or transposed.
#[derive(Clone, Copy, Debug)]
pub struct Operand<'a, T> {
    /// The stored matrix, row-major.
    pub(crate) data: &'a [T],
    /// True when the product uses the transpose of the stored matrix.
    pub(crate) transposed: bool,
}

impl<'a, T> Operand<'a, T> {
    /// The matrix as stored.
    pub fn plain(data: &'a [T]) -> Self {
        Operand { data, transposed: false }
    }

    /// The transpose of the stored matrix.
    pub fn transposed(data: &'a [T]) -> Self {
        Operand { data, transposed: true }
    }

    /// The stored matrix, transposed when `transposed`.
    pub fn new(data: &'a [T], transposed: bool) -> Self {
        Operand { data, transposed }
    }
}

/// `C [m, n] = alpha op(A) op(B) (+ C when accumulating)` with `op(A)` `[m, k]` and `op(B)` `[k, n]`: the
/// sizes and operands of one GEMM. A transposed `A` is stored as `[k, m]`, a transposed `B` as `[n, k]`.
#[derive(Clone, Copy, Debug)]
pub struct Gemm<'a, T> {
    /// Rows of `C`.
    pub(crate) m: usize,
    /// Columns of `C`.
    pub(crate) n: usize,
    /// The reduction length.
    pub(crate) k: usize,
    /// The left operand.
    pub(crate) a: Operand<'a, T>,
    /// The right operand.
    pub(crate) b: Operand<'a, T>,
    /// Scale of the product.
    pub(crate) alpha: T,
    /// Add the product to `C` instead of replacing it.
    pub(crate) accumulate: bool,
}

impl<'a, T: Float> Gemm<'a, T> {
    /// `C = op(A) op(B)` for sizes `[m, n, k]`.
    pub fn new([m, n, k]: [usize; 3], a: Operand<'a, T>, b: Operand<'a, T>) -> Self {
        Gemm { m, n, k, a, b, alpha: T::ONE, accumulate: false }
    }

    /// The same product scaled by `alpha`.
    pub fn alpha(self, alpha: T) -> Self {
        Gemm { alpha, ..self }
    }

    /// The same product, added to `C` when `accumulate`.
    pub fn accumulate(self, accumulate: bool) -> Self {
        Gemm { accumulate, ..self }
    }

    /// Runs the product into `c` (`[m, n]`) on the device in force ([`crate::device`]) and, on the
    /// CPU, at the kernel level in force ([`kernel_level`]).
    ///
    /// Panics on slices shorter than the sizes: callers (the ops) check shapes first and report them
    /// as errors.
    pub(crate) fn run(self, c: &mut [T]) {
        let parallel = gemm_par(self.m, self.n, self.k);
        #[cfg(feature = "cuda")]
        if crate::device::current() == crate::device::Device::Cuda && parallel {
            match T::cuda_gemm(self, c) {
                Ok(()) => return,
                Err(e) => warn_cuda_fallback(&e),
            }
        }
        self.run_cpu(kernel_level(), c, parallel);
    }

    /// Runs the product on the CPU at `level` (f32; f64 always runs through faer), spread over
    /// rayon's threads when `parallel`: what [`Gemm::run`] does, with the choices made by the caller
    /// (the kernel tests and benchmarks).
    pub(crate) fn run_cpu(self, level: KernelLevel, c: &mut [T], parallel: bool) {
        match (as_f32(self.a.data), as_f32(self.b.data), as_f32_mut(c)) {
            (Some(a), Some(b), Some(c)) => {
                let p = engine::Product {
                    m: self.m,
                    n: self.n,
                    k: self.k,
                    a: Operand { data: a, transposed: self.a.transposed },
                    b: Operand { data: b, transposed: self.b.transposed },
                    alpha: self.alpha.to_f64() as f32,
                    accumulate: self.accumulate,
                };
                engine::gemm_f32(level, p, c, parallel);
                clear_upper_state();
            }
            _ => T::faer_gemm(self, c, parallel),
        }
    }
}

impl<T: Float> Gemm<'_, T> {
    /// Runs the product through faer whatever the element type: the reference the f32 kernels are
    /// checked against.
    #[cfg(test)]
    pub(crate) fn run_faer(self, c: &mut [T], parallel: bool) {
        T::faer_gemm(self, c, parallel)
    }
}

/// `C = alpha op(A) op(B) (+ C)`: runs `product` into `c` (see `Gemm::run`).
pub fn gemm<T: Float>(product: Gemm<'_, T>, c: &mut [T]) {
    product.run(c)
}

/// `s` as f32 when `T` is f32.
fn as_f32<T: 'static>(s: &[T]) -> Option<&[f32]> {
    // SAFETY: T is f32 (same type id), so the slice is one of f32.
    (TypeId::of::<T>() == TypeId::of::<f32>())
        .then(|| unsafe { std::slice::from_raw_parts(s.as_ptr() as *const f32, s.len()) })
}

/// `s` as f32 when `T` is f32.
fn as_f32_mut<T: 'static>(s: &mut [T]) -> Option<&mut [f32]> {
    // SAFETY: T is f32 (same type id), so the slice is one of f32.
    (TypeId::of::<T>() == TypeId::of::<f32>())
        .then(|| unsafe { std::slice::from_raw_parts_mut(s.as_mut_ptr() as *mut f32, s.len()) })
}

/// GPU GEMMs that failed and were rerun on the CPU in this process.
#[cfg(feature = "cuda")]
static CUDA_FALLBACKS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Reports every failed GPU GEMM with the running count; the product then runs on the CPU (exactly:
/// `cuda::gemm` leaves an accumulated C untouched when it fails).
#[cfg(feature = "cuda")]
fn warn_cuda_fallback(e: &crate::Error) {
    let n = CUDA_FALLBACKS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
    eprintln!("warning: cuBLAS GEMM failed ({e}); ran it on the CPU instead (GPU fallback #{n} in this run)");
}

/// The product through faer (f64, and the f32 reference of the benchmarks).
pub(crate) fn faer_gemm<T>(g: Gemm<'_, T>, c: &mut [T], parallel: bool)
where
    T: faer::traits::ComplexField + Copy,
{
    let (m, n, k) = (g.m, g.n, g.k);
    assert_eq!(g.a.data.len(), m * k, "gemm: A has {} elements, expected {m}x{k}", g.a.data.len());
    assert_eq!(g.b.data.len(), k * n, "gemm: B has {} elements, expected {k}x{n}", g.b.data.len());
    assert_eq!(c.len(), m * n, "gemm: C has {} elements, expected {m}x{n}", c.len());
    if m == 0 || n == 0 {
        return;
    }
    let a_ref = if g.a.transposed {
        MatRef::from_row_major_slice(g.a.data, k, m).transpose()
    } else {
        MatRef::from_row_major_slice(g.a.data, m, k)
    };
    let b_ref = if g.b.transposed {
        MatRef::from_row_major_slice(g.b.data, n, k).transpose()
    } else {
        MatRef::from_row_major_slice(g.b.data, k, n)
    };
    let mut c_mut = MatMut::from_row_major_slice_mut(c, m, n);
    let accum = if g.accumulate { Accum::Add } else { Accum::Replace };
    if k == 0 {
        if !g.accumulate {
            c_mut.fill(faer::traits::ComplexField::zero_impl());
        }
        return;
    }
    let par = if parallel { Par::rayon(0) } else { Par::Seq };
    matmul(c_mut, accum, a_ref, b_ref, g.alpha, par);
    clear_upper_state();
    if parallel {
        rayon::broadcast(|_| clear_upper_state());
    }
}

/// Executes `vzeroupper` on the calling thread when the CPU has AVX (a no-op elsewhere).
///
/// Vector kernels return with the upper halves of the vector registers dirty; until a `vzeroupper`,
/// every later legacy-SSE instruction on that thread (plain x86-64 Rust code, libm's `exp`) pays a
/// state-transition penalty, measured at up to 25x on a cross-entropy.
pub(crate) fn clear_upper_state() {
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

    #[test]
    fn gemm_matches_naive_for_all_transposes_in_f32_and_f64() {
        let (m, n, k) = (7, 5, 9);
        let a: Vec<f64> = (0..m * k).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let b: Vec<f64> = (0..k * n).map(|i| ((i * 13 % 7) as f64) - 3.0).collect();
        let (a32, b32): (Vec<f32>, Vec<f32>) =
            (a.iter().map(|&v| v as f32).collect(), b.iter().map(|&v| v as f32).collect());
        for ta in [false, true] {
            for tb in [false, true] {
                let want = test_support::naive(m, n, k, &a, ta, &b, tb, None, 1.0);
                let mut c = vec![1.0; m * n];
                let g = Gemm::new([m, n, k], Operand::new(&a[..], ta), Operand::new(&b[..], tb));
                gemm(g, &mut c);
                assert_eq!(c, want, "f64 ta={ta} tb={tb}");
                gemm(g.accumulate(true), &mut c);
                let twice: Vec<f64> = want.iter().map(|v| 2.0 * v).collect();
                assert_eq!(c, twice, "f64 accumulate ta={ta} tb={tb}");
                // Integer-valued inputs: the f32 kernels are exact too.
                let mut c32 = vec![1.0f32; m * n];
                gemm(Gemm::new([m, n, k], Operand::new(&a32[..], ta), Operand::new(&b32[..], tb)).alpha(2.0), &mut c32);
                let got: Vec<f64> = c32.iter().map(|&v| v as f64 / 2.0).collect();
                assert_eq!(got, want, "f32 ta={ta} tb={tb}");
            }
        }
    }

    #[test]
    fn the_f32_reference_path_agrees_with_the_kernels() {
        let (m, n, k) = (130, 70, 300);
        let a: Vec<f32> = (0..m * k).map(|i| ((i as f32) * 0.618).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i as f32) * 0.377).cos()).collect();
        let g = Gemm::new([m, n, k], Operand::plain(&a[..]), Operand::plain(&b[..]));
        let mut ours = vec![0f32; m * n];
        g.run_cpu(KernelLevel::best_supported(), &mut ours, false);
        let mut reference = vec![0f32; m * n];
        g.run_faer(&mut reference, false);
        let want: Vec<f64> = reference.iter().map(|&v| v as f64).collect();
        test_support::assert_close(&ours, &want, 1e-4, "kernels against faer");
    }
}

//! The element types a tensor can hold: `f32` (training) and `f64` (gradient checks).

use std::fmt::{Debug, Display};
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// A real floating-point element type: implemented for `f32` and `f64` only.
pub trait Float:
    Copy
    + Send
    + Sync
    + 'static
    + Debug
    + Display
    + Default
    + PartialEq
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + Sum
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// `"f32"` or `"f64"`.
    const NAME: &'static str;
    /// Converts from f64 (rounding for f32).
    fn from_f64(v: f64) -> Self;
    /// Converts to f64 (exact).
    fn to_f64(self) -> f64;
    /// e^x.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Larger of two values (NaN-propagating is not guaranteed).
    fn max(self, other: Self) -> Self;
    /// Smaller of two values.
    fn min(self, other: Self) -> Self;
    /// True unless NaN or infinite.
    fn is_finite(self) -> bool;
    /// `self * a + b` with one rounding where the hardware has FMA.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Dense GEMM `C = alpha op(A) op(B) (+ C when accumulate)` on row-major slices, via faer.
    ///
    /// `op(A)` is `[m, k]`, `op(B)` is `[k, n]`, `C` is `[m, n]`; `ta`/`tb` mean the stored matrix is the
    /// transpose (`A` stored as `[k, m]`, `B` as `[n, k]`). `parallel` selects faer's rayon path.
    #[allow(clippy::too_many_arguments)]
    fn gemm(
        m: usize,
        n: usize,
        k: usize,
        a: &[Self],
        ta: bool,
        b: &[Self],
        tb: bool,
        c: &mut [Self],
        alpha: Self,
        accumulate: bool,
        parallel: bool,
    );
    /// `C += alpha A^T B` for row-major `A [k, m]`, `B [k, n]`, `C [m, n]` on the calling thread (the
    /// split-K pieces of weight gradients): our own kernel for f32, faer for f64.
    fn seq_gemm_atb(m: usize, n: usize, k: usize, a: &[Self], b: &[Self], alpha: Self, c: &mut [Self]);
    /// The same product through cuBLAS on the GPU (builds with the `cuda` feature only).
    #[cfg(feature = "cuda")]
    #[allow(clippy::too_many_arguments)]
    fn cuda_gemm(
        m: usize,
        n: usize,
        k: usize,
        a: &[Self],
        ta: bool,
        b: &[Self],
        tb: bool,
        c: &mut [Self],
        alpha: Self,
        accumulate: bool,
    ) -> crate::Result<()>;
}

macro_rules! impl_float {
    ($t:ty, $name:literal) => {
        impl Float for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAME: &'static str = $name;
            #[inline]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline]
            fn max(self, other: Self) -> Self {
                if self >= other {
                    self
                } else {
                    other
                }
            }
            #[inline]
            fn min(self, other: Self) -> Self {
                if self <= other {
                    self
                } else {
                    other
                }
            }
            #[inline]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline]
            fn mul_add(self, a: Self, b: Self) -> Self {
                // Plain multiply-add: `f*::mul_add` is a libm call without target FMA, and results must not
                // depend on which one a build picks.
                self * a + b
            }
            fn gemm(
                m: usize,
                n: usize,
                k: usize,
                a: &[Self],
                ta: bool,
                b: &[Self],
                tb: bool,
                c: &mut [Self],
                alpha: Self,
                accumulate: bool,
                parallel: bool,
            ) {
                crate::linalg::faer_gemm::<$t>(m, n, k, a, ta, b, tb, c, alpha, accumulate, parallel)
            }
            fn seq_gemm_atb(m: usize, n: usize, k: usize, a: &[Self], b: &[Self], alpha: Self, c: &mut [Self]) {
                seq_gemm_atb_impl(m, n, k, a, b, alpha, c)
            }
            #[cfg(feature = "cuda")]
            fn cuda_gemm(
                m: usize,
                n: usize,
                k: usize,
                a: &[Self],
                ta: bool,
                b: &[Self],
                tb: bool,
                c: &mut [Self],
                alpha: Self,
                accumulate: bool,
            ) -> crate::Result<()> {
                Ok(crate::cuda::gemm::<$t>(m, n, k, a, ta, b, tb, c, alpha, accumulate)?)
            }
        }
    };
}

fn seq_gemm_atb_impl<T: Float>(m: usize, n: usize, k: usize, a: &[T], b: &[T], alpha: T, c: &mut [T]) {
    // Reinterpret as f32 only when T is f32 (checked by type id): f32 has our own kernel.
    if std::any::TypeId::of::<T>() == std::any::TypeId::of::<f32>() {
        // SAFETY: T is f32 (same type, same layout).
        let (a, b, c, alpha) = unsafe {
            (
                std::slice::from_raw_parts(a.as_ptr() as *const f32, a.len()),
                std::slice::from_raw_parts(b.as_ptr() as *const f32, b.len()),
                std::slice::from_raw_parts_mut(c.as_mut_ptr() as *mut f32, c.len()),
                alpha.to_f64() as f32,
            )
        };
        crate::linalg::atb_f32(m, n, k, a, b, alpha, c);
    } else {
        T::gemm(m, n, k, a, true, b, false, c, alpha, true, false);
    }
}

impl_float!(f32, "f32");
impl_float!(f64, "f64");

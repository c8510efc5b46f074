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
    /// The GEMM `g` into `c` through faer (f64 products, and the f32 reference of the benchmarks);
    /// `parallel` selects faer's rayon path.
    fn faer_gemm(g: crate::linalg::Gemm<'_, Self>, c: &mut [Self], parallel: bool);
    /// The GEMM `g` into `c` through cuBLAS on the GPU (builds with the `cuda` feature only).
    #[cfg(feature = "cuda")]
    fn cuda_gemm(g: crate::linalg::Gemm<'_, Self>, c: &mut [Self]) -> crate::Result<()>;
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
            fn faer_gemm(g: crate::linalg::Gemm<'_, Self>, c: &mut [Self], parallel: bool) {
                crate::linalg::faer_gemm::<$t>(g, c, parallel)
            }
            #[cfg(feature = "cuda")]
            fn cuda_gemm(g: crate::linalg::Gemm<'_, Self>, c: &mut [Self]) -> crate::Result<()> {
                Ok(crate::cuda::gemm::<$t>(g, c)?)
            }
        }
    };
}

impl_float!(f32, "f32");
impl_float!(f64, "f64");

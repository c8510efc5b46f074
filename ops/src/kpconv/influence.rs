//! The linear kernel-point influence `max(0, 1 - |y - P_k| / sigma)` of one centred neighbour `y`.
//!
//! About 88% of the (neighbour, kernel point) influences are zero on LiDAR clouds: every pass evaluates the
//! K squared distances at once (a short loop the compiler vectorises) into a bit mask, then visits only the
//! set bits: one square root and one feature row update per non-zero influence.

use autograd::Float;

/// Kernel points in structure-of-arrays form, padded to a multiple of 8 with far-away points.
pub(crate) struct Influence<T> {
    kx: Vec<T>,
    ky: Vec<T>,
    kz: Vec<T>,
    k: usize,
    sigma: T,
    sigma2: T,
}

/// Padding coordinate: its squared distance to any real offset is far above sigma^2, yet finite in f32.
const FAR: f64 = 1e15;

impl<T: Float> Influence<T> {
    /// Prepares the kernel points `[K, 3]` (K <= 64, checked by the geometry) and the extent `sigma`.
    pub(crate) fn new(kernel_points: &[[T; 3]], sigma: T) -> Self {
        let k = kernel_points.len();
        let padded = k.div_ceil(8) * 8;
        let col = |a: usize| -> Vec<T> {
            (0..padded).map(|j| kernel_points.get(j).map_or(T::from_f64(FAR), |p| p[a])).collect()
        };
        Influence { kx: col(0), ky: col(1), kz: col(2), k, sigma, sigma2: sigma * sigma }
    }

    /// Length of the influence scratch buffer `for_each` needs.
    pub(crate) fn scratch_len(&self) -> usize {
        self.kx.len()
    }

    /// Number of kernel points K.
    #[inline(always)]
    pub(crate) fn k(&self) -> usize {
        self.k
    }

    /// The kernel points within sigma of the centred neighbour `y = s - q`, as a bit mask (bit `k` set when
    /// `|y - P_k|^2 < sigma^2`); `d2` (scratch of [`scratch_len`](Self::scratch_len)) receives the squared
    /// distances for [`weight`](Self::weight). All K distances at once: a short loop the compiler vectorises.
    #[inline(always)]
    pub(crate) fn hits(&self, y: [T; 3], d2: &mut [T]) -> u64 {
        let d2 = &mut d2[..self.kx.len()];
        for (((d, &px), &py), &pz) in d2.iter_mut().zip(&self.kx).zip(&self.ky).zip(&self.kz) {
            let (dx, dy, dz) = (y[0] - px, y[1] - py, y[2] - pz);
            *d = dx * dx + dy * dy + dz * dz;
        }
        let mut mask = 0u64;
        for (k, &d) in d2[..self.k].iter().enumerate() {
            mask |= ((d < self.sigma2) as u64) << k;
        }
        mask
    }

    /// The influence `1 - sqrt(d2[k]) / sigma` (the reference form, not a multiply by 1/sigma) of a hit `k`;
    /// it can still round to `<= 0` right at the boundary, so callers keep only `> 0`.
    #[inline(always)]
    pub(crate) fn weight(&self, d2: &[T], k: usize) -> T {
        T::ONE - d2[k].sqrt() / self.sigma
    }

    /// The dense influence row `[K]` of `y` (zeros included); for tests and debugging.
    #[cfg(test)]
    pub(crate) fn dense(&self, y: [T; 3]) -> Vec<T> {
        let mut d2 = vec![T::ZERO; self.scratch_len()];
        let mask = self.hits(y, &mut d2);
        (0..self.k).map(|k| if mask >> k & 1 == 1 { self.weight(&d2, k).max(T::ZERO) } else { T::ZERO }).collect()
    }
}

/// A kernel body to run compiled for the best instruction set of this CPU (AVX2+FMA where present).
///
/// Bodies only do elementwise arithmetic (no reassociated sums, and Rust never contracts `a + w * x`
/// into an FMA), so every instruction set gives bit-identical results. Implementations mark `run`
/// `#[inline(always)]` and call only `#[inline(always)]` helpers, so that the whole body is compiled
/// inside pulp's target-feature function.
pub(crate) trait SimdBody {
    /// Runs the body.
    fn run(self);
}

struct Dispatch<B>(B);

impl<B: SimdBody> pulp::WithSimd for Dispatch<B> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.0.run()
    }
}

/// Runs `body` through pulp's runtime instruction-set dispatch, or compiled for the baseline when the
/// portable kernel level is forced (`PANOSTER_CPU=portable`; the bits are the same either way).
#[inline]
pub(crate) fn with_simd<B: SimdBody>(body: B) {
    if autograd::linalg::kernel_level() == autograd::linalg::KernelLevel::Portable {
        body.run()
    } else {
        pulp::Arch::new().dispatch(Dispatch(body))
    }
}

/// `acc += w * x`, elementwise (the row-accumulation of the fused gathers).
#[inline(always)]
pub(crate) fn axpy<T: Float>(acc: &mut [T], w: T, x: &[T]) {
    for (a, &v) in acc.iter_mut().zip(x) {
        *a += w * v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_influence_matches_the_formula_and_skips_far_points() {
        let kp = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.5]];
        let inf = Influence::<f64>::new(&kp, 0.2);
        let w = inf.dense([0.05, 0.0, 0.0]);
        assert!((w[0] - (1.0 - 0.05 / 0.2)).abs() < 1e-15);
        assert!((w[1] - (1.0 - 0.05 / 0.2)).abs() < 1e-15);
        assert_eq!(w[2], 0.0);
        // Exactly at sigma: zero influence.
        assert_eq!(inf.dense([0.2, 0.0, 0.0])[0], 0.0);
        // The shadow point (1e6 away) has no influence.
        assert!(inf.dense([1e6, 1e6, 1e6]).iter().all(|&v| v == 0.0));
    }
}

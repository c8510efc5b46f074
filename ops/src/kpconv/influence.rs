//! The linear kernel-point influence `max(0, 1 - |y - P_k| / sigma)` of one centred neighbour `y`.
//!
//! About 88% of the (neighbour, kernel point) influences are zero on LiDAR clouds: every pass evaluates the
//! K squared distances (a short loop the compiler vectorises), then touches features only for the kernel
//! points within sigma.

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
    /// Prepares the kernel points `[K, 3]` and the influence extent `sigma`.
    pub(crate) fn new(kernel_points: &[[T; 3]], sigma: T) -> Self {
        let k = kernel_points.len();
        let padded = k.div_ceil(8) * 8;
        let col = |a: usize| -> Vec<T> {
            (0..padded)
                .map(|j| kernel_points.get(j).map_or(T::from_f64(FAR), |p| p[a]))
                .collect()
        };
        Influence {
            kx: col(0),
            ky: col(1),
            kz: col(2),
            k,
            sigma,
            sigma2: sigma * sigma,
        }
    }

    /// Length of the squared-distance scratch buffer `for_each` needs.
    pub(crate) fn scratch_len(&self) -> usize {
        self.kx.len()
    }

    /// Calls `f(k, w)` for each kernel point `k` (ascending) whose influence `w` on the centred neighbour
    /// `y = s - q` is non-zero. `d2` is scratch of [`scratch_len`](Self::scratch_len).
    #[inline(always)]
    pub(crate) fn for_each(&self, y: [T; 3], d2: &mut [T], mut f: impl FnMut(usize, T)) {
        let d2 = &mut d2[..self.kx.len()];
        for ((((d, &px), &py), &pz), _) in d2
            .iter_mut()
            .zip(&self.kx)
            .zip(&self.ky)
            .zip(&self.kz)
            .zip(0..)
        {
            let (dx, dy, dz) = (y[0] - px, y[1] - py, y[2] - pz);
            *d = dx * dx + dy * dy + dz * dz;
        }
        for (k, &dk) in d2[..self.k].iter().enumerate() {
            if dk < self.sigma2 {
                // The reference form 1 - sqrt(d2) / sigma (not a multiply by 1/sigma), clamped at 0.
                let w = T::ONE - dk.sqrt() / self.sigma;
                if w > T::ZERO {
                    f(k, w);
                }
            }
        }
    }

    /// The dense influence row `[K]` of `y` (zeros included); for tests and debugging.
    #[cfg(test)]
    pub(crate) fn dense(&self, y: [T; 3]) -> Vec<T> {
        let mut d2 = vec![T::ZERO; self.scratch_len()];
        let mut out = vec![T::ZERO; self.k];
        self.for_each(y, &mut d2, |k, w| out[k] = w);
        out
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

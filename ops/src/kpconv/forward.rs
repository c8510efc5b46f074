//! KPConv forward: per block of queries, the fused gather + influence + `[K, Cin]` accumulation into a
//! scratch buffer, then one GEMM with the `[K*Cin, Cout]` weights.

use super::influence::{axpy, with_simd, Influence, SimdBody};
use super::{KpConvGeometry, BLOCK};
use crate::error::Result;
use autograd::linalg::{gemm, Gemm, Operand};
use autograd::parallel::in_task;
use autograd::parallel::split_min_len as min_len;
use autograd::Float;
use rayon::prelude::*;

/// The fused gather of queries `q0..q0 + rows`: fills `a` (`[rows, K*Cin]`) with
/// `A[i,k,:] = sum_h w[i,k,h] x[nb[i,h], :]`, skipping shadow slots and zero influences.
pub(crate) struct AccumulateBlock<'a, T> {
    pub(crate) g: &'a KpConvGeometry<'a, T>,
    pub(crate) inf: &'a Influence<T>,
    pub(crate) x: &'a [T],
    pub(crate) cin: usize,
    pub(crate) q0: usize,
    pub(crate) a: &'a mut [T],
    pub(crate) w: &'a mut [T],
}

impl<T: Float> SimdBody for AccumulateBlock<'_, T> {
    #[inline(always)]
    fn run(self) {
        let AccumulateBlock { g, inf, x, cin, q0, a, w } = self;
        let kc = inf.k() * cin;
        let shadow = g.neighbors.n_support() as u32;
        a.fill(T::ZERO);
        for (r, ai) in a.chunks_exact_mut(kc).enumerate() {
            let i = q0 + r;
            let q = g.query_points[i];
            for &m in g.neighbors.row(i) {
                if m == shadow {
                    continue;
                }
                let s = g.support_points[m as usize];
                let xm = &x[m as usize * cin..][..cin];
                let mut mask = inf.hits([s[0] - q[0], s[1] - q[1], s[2] - q[2]], w);
                while mask != 0 {
                    let k = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let wk = inf.weight(w, k);
                    if wk > T::ZERO {
                        axpy(&mut ai[k * cin..][..cin], wk, xm);
                    }
                }
            }
        }
    }
}

/// KPConv forward: `features` `[Ns, Cin]`, `weights` `[K, Cin, Cout]` -> output `[N, Cout]`.
pub fn kpconv_forward<T: Float>(
    g: &KpConvGeometry<T>,
    features: &[T],
    weights: &[T],
    cin: usize,
    cout: usize,
) -> Result<Vec<T>> {
    const OP: &str = "kpconv";
    g.validate(OP)?;
    g.check_features(OP, features, cin)?;
    g.check_weights(OP, weights, cin, cout)?;
    Ok(forward_unchecked(g, features, weights, cin, cout))
}

/// [`kpconv_forward`] on inputs already validated.
pub(crate) fn forward_unchecked<T: Float>(
    g: &KpConvGeometry<T>,
    features: &[T],
    weights: &[T],
    cin: usize,
    cout: usize,
) -> Vec<T> {
    let n = g.query_points.len();
    let kc = g.k() * cin;
    let mut out = vec![T::ZERO; n * cout];
    if cout == 0 {
        return out;
    }
    let inf = Influence::new(g.kernel_points, g.sigma);
    out.par_chunks_mut(BLOCK * cout).enumerate().with_min_len(min_len()).for_each_init(
        || (vec![T::ZERO; BLOCK * kc], vec![T::ZERO; inf.scratch_len()]),
        |(a, w), (b, out_blk)| {
            in_task(|| {
                let rows = out_blk.len() / cout;
                let a = &mut a[..rows * kc];
                with_simd(AccumulateBlock { g, inf: &inf, x: features, cin, q0: b * BLOCK, a: &mut *a, w });
                gemm(Gemm::new([rows, cout, kc], Operand::plain(a), Operand::plain(weights)), out_blk);
            })
        },
    );
    out
}

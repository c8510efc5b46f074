//! KPConv forward: per block of queries, the fused gather + influence + `[K, Cin]` accumulation into a
//! scratch buffer, then one GEMM with the `[K*Cin, Cout]` weights.

use super::influence::{axpy, Influence};
use super::{KpConvGeometry, BLOCK};
use crate::error::Result;
use autograd::Float;
use rayon::prelude::*;

/// Fills `a` (`[q1 - q0, K*Cin]`) with the influence-weighted neighbour features of queries `q0..q1`.
pub(crate) fn accumulate_block<T: Float>(
    g: &KpConvGeometry<T>,
    inf: &Influence<T>,
    x: &[T],
    cin: usize,
    q0: usize,
    a: &mut [T],
    d2: &mut [T],
) {
    let kc = g.k() * cin;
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
            inf.for_each([s[0] - q[0], s[1] - q[1], s[2] - q[2]], d2, |k, w| {
                axpy(&mut ai[k * cin..][..cin], w, xm)
            });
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
    let n = g.query_points.len();
    let kc = g.k() * cin;
    let mut out = vec![T::ZERO; n * cout];
    if cout == 0 {
        return Ok(out);
    }
    let inf = Influence::new(g.kernel_points, g.sigma);
    out.par_chunks_mut(BLOCK * cout).enumerate().for_each_init(
        || (vec![T::ZERO; BLOCK * kc], vec![T::ZERO; inf.scratch_len()]),
        |(a, d2), (b, out_blk)| {
            let rows = out_blk.len() / cout;
            let a = &mut a[..rows * kc];
            accumulate_block(g, &inf, features, cin, b * BLOCK, a, d2);
            autograd::linalg::gemm(
                rows,
                cout,
                kc,
                a,
                false,
                weights,
                false,
                out_blk,
                T::ONE,
                false,
            );
        },
    );
    Ok(out)
}

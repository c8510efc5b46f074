//! KPConv backward: the weight gradient (query blocks, `A` recomputed, fixed-chunk partial sums) and the
//! feature gradient (support blocks over the inverse neighbour index, one GEMM with `W^T` per block).

use super::forward::accumulate_block;
use super::influence::{axpy, Influence};
use super::{KpConvGeometry, BLOCK, GRAD_W_CHUNK};
use crate::error::Result;
use autograd::Float;
use rayon::prelude::*;

/// Gradient of the loss with respect to the weights, `[K, Cin, Cout]`, given `grad_out` `[N, Cout]`.
///
/// `dW = sum_i A[i]^T dOut[i]`: each chunk of [`GRAD_W_CHUNK`] queries sums its blocks into its own
/// partial `dW^T` (`[Cout, K*Cin]`, the faster GEMM shape), and the partials are added in chunk order.
pub fn kpconv_grad_weights<T: Float>(
    g: &KpConvGeometry<T>,
    features: &[T],
    grad_out: &[T],
    cin: usize,
    cout: usize,
) -> Result<Vec<T>> {
    const OP: &str = "kpconv_grad_weights";
    g.validate(OP)?;
    g.check_features(OP, features, cin)?;
    g.check_out(OP, "grad_out", grad_out, cout)?;
    let n = g.query_points.len();
    let kc = g.k() * cin;
    let inf = Influence::new(g.kernel_points, g.sigma);
    let partials: Vec<Vec<T>> = (0..n.div_ceil(GRAD_W_CHUNK))
        .into_par_iter()
        .map_init(
            || (vec![T::ZERO; BLOCK * kc], vec![T::ZERO; inf.scratch_len()]),
            |(a, d2), c| {
                let mut part = vec![T::ZERO; cout * kc];
                let end = ((c + 1) * GRAD_W_CHUNK).min(n);
                for q0 in (c * GRAD_W_CHUNK..end).step_by(BLOCK) {
                    let rows = (end - q0).min(BLOCK);
                    let a = &mut a[..rows * kc];
                    accumulate_block(g, &inf, features, cin, q0, a, d2);
                    let dy = &grad_out[q0 * cout..(q0 + rows) * cout];
                    // part[o, :] += sum_r dy[r, o] a[r, :]
                    autograd::linalg::gemm(
                        cout,
                        kc,
                        rows,
                        dy,
                        true,
                        a,
                        false,
                        &mut part,
                        T::ONE,
                        true,
                    );
                }
                part
            },
        )
        .collect();
    let mut sum_t = vec![T::ZERO; cout * kc];
    for p in &partials {
        sum_t.iter_mut().zip(p).for_each(|(s, &v)| *s += v);
    }
    // [Cout, K*Cin] -> [K*Cin, Cout]
    let mut gw = vec![T::ZERO; kc * cout];
    for o in 0..cout {
        for j in 0..kc {
            gw[j * cout + o] = sum_t[o * kc + j];
        }
    }
    Ok(gw)
}

/// Gradient of the loss with respect to the support features, `[Ns, Cin]`, given `grad_out` `[N, Cout]`.
///
/// The transposed convolution: for each support `m`, `B[m,k,:] = sum_{(i,h) -> m} w[i,k,h] dOut[i,:]`
/// over its inverse-index slots (ascending), then `dx[m] = B[m] @ W^T`; one task owns each support block.
pub fn kpconv_grad_features<T: Float>(
    g: &KpConvGeometry<T>,
    weights: &[T],
    grad_out: &[T],
    cin: usize,
    cout: usize,
) -> Result<Vec<T>> {
    const OP: &str = "kpconv_grad_features";
    g.validate(OP)?;
    g.check_weights(OP, weights, cin, cout)?;
    g.check_out(OP, "grad_out", grad_out, cout)?;
    let ns = g.support_points.len();
    let k = g.k();
    let kco = k * cout;
    let mut dx = vec![T::ZERO; ns * cin];
    if cin == 0 {
        return Ok(dx);
    }
    // W^T as [K*Cout, Cin]: wt[(k*Cout + o), c] = W[k, c, o].
    let mut wt = vec![T::ZERO; kco * cin];
    for kk in 0..k {
        for c in 0..cin {
            for o in 0..cout {
                wt[(kk * cout + o) * cin + c] = weights[(kk * cin + c) * cout + o];
            }
        }
    }
    let inf = Influence::new(g.kernel_points, g.sigma);
    let inv = g.neighbors.inverse();
    let h = g.neighbors.h();
    dx.par_chunks_mut(BLOCK * cin).enumerate().for_each_init(
        || (vec![T::ZERO; BLOCK * kco], vec![T::ZERO; inf.scratch_len()]),
        |(bm, d2), (b, dx_blk)| {
            let rows = dx_blk.len() / cin;
            let bm = &mut bm[..rows * kco];
            bm.fill(T::ZERO);
            for (r, bmr) in bm.chunks_exact_mut(kco).enumerate() {
                let m = b * BLOCK + r;
                let s = g.support_points[m];
                for &slot in inv.slots_of(m) {
                    let i = slot as usize / h;
                    let q = g.query_points[i];
                    let dy = &grad_out[i * cout..][..cout];
                    inf.for_each([s[0] - q[0], s[1] - q[1], s[2] - q[2]], d2, |kk, w| {
                        axpy(&mut bmr[kk * cout..][..cout], w, dy)
                    });
                }
            }
            autograd::linalg::gemm(rows, cin, kco, bm, false, &wt, false, dx_blk, T::ONE, false);
        },
    );
    Ok(dx)
}

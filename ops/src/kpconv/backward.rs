//! KPConv backward: the weight gradient (query blocks, `A` recomputed, fixed-chunk partial sums) and the
//! feature gradient (support blocks over the inverse neighbour index, one GEMM with `W^T` per block).

use super::forward::AccumulateBlock;
use super::influence::{axpy, with_simd, Influence, SimdBody};
use super::{KpConvGeometry, BLOCK, GRAD_W_CHUNK};
use crate::error::Result;
use autograd::linalg::{gemm, Gemm, Operand};
use autograd::parallel::in_task;
use autograd::parallel::{join, split_min_len as min_len};
use autograd::Float;
use rayon::prelude::*;

/// Gradient of the loss with respect to the weights, `[K, Cin, Cout]`, given `grad_out` `[N, Cout]`.
///
/// `dW = sum_i A[i]^T dOut[i]`, with `A` recomputed per block of queries. Chunks of `GRAD_W_CHUNK` (1024)
/// queries are the leaves of a binary tree fixed by `N` alone; each leaf accumulates its blocks into a
/// partial `dW^T` (`[Cout, K*Cin]`, the faster GEMM shape), and each inner node adds its right half into
/// its left. The sum is the same for any thread count, and only a few partials are alive at a time.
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
    Ok(grad_weights_unchecked(g, features, grad_out, cin, cout))
}

/// [`kpconv_grad_weights`] on inputs already validated.
pub(crate) fn grad_weights_unchecked<T: Float>(
    g: &KpConvGeometry<T>,
    features: &[T],
    grad_out: &[T],
    cin: usize,
    cout: usize,
) -> Vec<T> {
    let n = g.query_points.len();
    let kc = g.k() * cin;
    let inf = Influence::new(g.kernel_points, g.sigma);
    let job = GradW { g, inf: &inf, x: features, dy: grad_out, cin, cout };
    let mut sum_t = vec![T::ZERO; cout * kc];
    job.reduce(0, n.div_ceil(GRAD_W_CHUNK), &mut sum_t);
    // [Cout, K*Cin] -> [K*Cin, Cout]
    let mut gw = vec![T::ZERO; kc * cout];
    for o in 0..cout {
        for j in 0..kc {
            gw[j * cout + o] = sum_t[o * kc + j];
        }
    }
    gw
}

/// The shared inputs of the weight-gradient tree.
struct GradW<'a, T> {
    g: &'a KpConvGeometry<'a, T>,
    inf: &'a Influence<T>,
    x: &'a [T],
    dy: &'a [T],
    cin: usize,
    cout: usize,
}

impl<T: Float> GradW<'_, T> {
    /// Adds the `dW^T` contribution of chunks `lo..hi` into `out` (`[Cout, K*Cin]`).
    fn reduce(&self, lo: usize, hi: usize, out: &mut [T]) {
        match hi - lo {
            0 => {}
            1 => in_task(|| self.leaf(lo, out)),
            len => {
                let mid = lo + len / 2;
                let mut right = vec![T::ZERO; out.len()];
                join(|| self.reduce(lo, mid, out), || self.reduce(mid, hi, &mut right));
                out.iter_mut().zip(&right).for_each(|(o, &r)| *o += r);
            }
        }
    }

    /// One chunk: its blocks of queries, each a fused gather into `A` then `out += dOut_blk^T A`.
    fn leaf(&self, chunk: usize, out: &mut [T]) {
        let (n, kc, cout) = (self.g.query_points.len(), self.inf.k() * self.cin, self.cout);
        let mut a = vec![T::ZERO; BLOCK * kc];
        let mut w = vec![T::ZERO; self.inf.scratch_len()];
        let end = ((chunk + 1) * GRAD_W_CHUNK).min(n);
        for q0 in (chunk * GRAD_W_CHUNK..end).step_by(BLOCK) {
            let rows = (end - q0).min(BLOCK);
            let a = &mut a[..rows * kc];
            with_simd(AccumulateBlock {
                g: self.g,
                inf: self.inf,
                x: self.x,
                cin: self.cin,
                q0,
                a: &mut *a,
                w: &mut w,
            });
            let dy = &self.dy[q0 * cout..(q0 + rows) * cout];
            // out[o, :] += sum_r dy[r, o] a[r, :]
            gemm(Gemm::new([cout, kc, rows], Operand::transposed(dy), Operand::plain(a)).accumulate(true), out);
        }
    }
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
    Ok(grad_features_unchecked(g, weights, grad_out, cin, cout))
}

/// [`kpconv_grad_features`] on inputs already validated.
pub(crate) fn grad_features_unchecked<T: Float>(
    g: &KpConvGeometry<T>,
    weights: &[T],
    grad_out: &[T],
    cin: usize,
    cout: usize,
) -> Vec<T> {
    let ns = g.support_points.len();
    let k = g.k();
    let kco = k * cout;
    let mut dx = vec![T::ZERO; ns * cin];
    if cin == 0 {
        return dx;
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
    dx.par_chunks_mut(BLOCK * cin).enumerate().with_min_len(min_len()).for_each_init(
        || (vec![T::ZERO; BLOCK * kco], vec![T::ZERO; inf.scratch_len()]),
        |(bm, w), (b, dx_blk)| {
            in_task(|| {
                let rows = dx_blk.len() / cin;
                let bm = &mut bm[..rows * kco];
                with_simd(ScatterBlock { g, inf: &inf, grad_out, cout, m0: b * BLOCK, bm: &mut *bm, w });
                gemm(Gemm::new([rows, cin, kco], Operand::plain(bm), Operand::plain(&wt)), dx_blk);
            })
        },
    );
    dx
}

/// The transposed gather of supports `m0..m0 + rows`: fills `bm` (`[rows, K*Cout]`) with
/// `B[m,k,:] = sum over the slots (i,h) reading m (ascending) of w[i,k,h] dOut[i,:]`.
struct ScatterBlock<'a, T> {
    g: &'a KpConvGeometry<'a, T>,
    inf: &'a Influence<T>,
    grad_out: &'a [T],
    cout: usize,
    m0: usize,
    bm: &'a mut [T],
    w: &'a mut [T],
}

impl<T: Float> SimdBody for ScatterBlock<'_, T> {
    #[inline(always)]
    fn run(self) {
        let ScatterBlock { g, inf, grad_out, cout, m0, bm, w } = self;
        let kco = inf.k() * cout;
        let inv = g.neighbors.inverse();
        let h = g.neighbors.h();
        bm.fill(T::ZERO);
        for (r, bmr) in bm.chunks_exact_mut(kco).enumerate() {
            let m = m0 + r;
            let s = g.support_points[m];
            for &slot in inv.slots_of(m) {
                let i = slot as usize / h;
                let q = g.query_points[i];
                let dy = &grad_out[i * cout..][..cout];
                let mut mask = inf.hits([s[0] - q[0], s[1] - q[1], s[2] - q[2]], w);
                while mask != 0 {
                    let k = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let wk = inf.weight(w, k);
                    if wk > T::ZERO {
                        axpy(&mut bmr[k * cout..][..cout], wk, dy);
                    }
                }
            }
        }
    }
}

//! Rigid KPConv (linear influence, sum aggregation): fused forward and backward kernels on slices.
//!
//! ```text
//! y[i,h]   = s[nb[i,h]] - q[i]
//! w[i,k,h] = max(0, 1 - |y[i,h] - P[k]| / sigma)
//! A[i,k,:] = sum_h w[i,k,h] x[nb[i,h], :]                 (shadow neighbours contribute nothing)
//! out[i,:] = A[i] (flattened [K*Cin]) @ W ([K*Cin, Cout])
//! ```
//! Nothing of size `[N, H, K, 3]`, `[N, H, Cin]` or `[N, K*Cin]` is materialised: queries are processed in
//! blocks whose `A` rows live in a per-task scratch buffer, followed by one GEMM per block. The backward
//! computes `dW = sum_i A[i]^T dOut[i]` by recomputing `A` per block (per-chunk partial sums added in chunk
//! order), and `dx` as the *transposed* convolution over the inverse neighbour index:
//! `dx[m] = B[m] (flattened [K*Cout]) @ W^T` with `B[m,k,:] = sum over slots (i,h) reading m of
//! w[i,k,h] dOut[i,:]`, so each support row is produced by exactly one task. Results do not depend on the
//! thread count.

mod backward;
mod forward;
mod influence;
mod op;

pub use backward::{kpconv_grad_features, kpconv_grad_weights};
pub use forward::kpconv_forward;
pub use op::{kpconv, SharedKpConvGeometry};

use crate::error::{check_finite_points, check_len, OpsError, Result};
use crate::neighbors::NeighborList;
use autograd::Float;

/// Queries (or supports) per block: one scratch `[block, K*C]` buffer and one GEMM per block. 96 rows are
/// whole row tiles of both x86 levels (16 x 6, 8 x 12), where 64 left a part-empty last tile, and the scratch
/// of a 64-channel layer (369 KB) still fits a 512 KB L2. The block changes no bits: each output element is
/// one multiply-add chain over its reduction, whatever rows are computed beside it.
pub(crate) const BLOCK: usize = 96;
/// Queries per leaf of the `dW` reduction tree; fixed, so `dW` does not depend on the thread count (nor on
/// [`BLOCK`]: within a leaf every element's chain runs over the leaf's queries in order).
pub(crate) const GRAD_W_CHUNK: usize = 1024;

/// The non-differentiable inputs of one KPConv: points, neighbours, kernel points and the extent sigma.
#[derive(Clone, Copy, Debug)]
pub struct KpConvGeometry<'a, T> {
    /// Query points `[N, 3]` (the output rows).
    pub query_points: &'a [[T; 3]],
    /// Support points `[Ns, 3]` (the feature rows).
    pub support_points: &'a [[T; 3]],
    /// Neighbours `[N, H]` of each query among the supports, shadow index `Ns`.
    pub neighbors: &'a NeighborList,
    /// Kernel points `[K, 3]`, already rotated and scaled to the layer radius.
    pub kernel_points: &'a [[T; 3]],
    /// Influence extent sigma (KP_extent, metres).
    pub sigma: T,
}

impl<T: Float> KpConvGeometry<'_, T> {
    /// Number of kernel points K.
    pub(crate) fn k(&self) -> usize {
        self.kernel_points.len()
    }

    /// Checks shapes and values: point counts match the neighbour list, coordinates and sigma are finite.
    pub(crate) fn validate(&self, op: &'static str) -> Result<()> {
        let nb = self.neighbors;
        if self.query_points.len() != nb.n_query() {
            return Err(OpsError::new(
                op,
                format!(
                    "query_points has {} rows but neighbors is [{}, {}]",
                    self.query_points.len(),
                    nb.n_query(),
                    nb.h()
                ),
            ));
        }
        if self.support_points.len() != nb.n_support() {
            return Err(OpsError::new(
                op,
                format!(
                    "support_points has {} rows but neighbors indexes {} supports (shadow index {})",
                    self.support_points.len(),
                    nb.n_support(),
                    nb.n_support()
                ),
            ));
        }
        if self.kernel_points.is_empty() || self.kernel_points.len() > 64 {
            return Err(OpsError::new(
                op,
                format!("kernel_points has {} rows; 1 to 64 are supported", self.kernel_points.len()),
            ));
        }
        if !(self.sigma.is_finite() && self.sigma > T::ZERO) {
            return Err(OpsError::new(op, format!("sigma = {} must be finite and > 0", self.sigma)));
        }
        check_finite_points(op, "query_points", self.query_points)?;
        check_finite_points(op, "support_points", self.support_points)?;
        check_finite_points(op, "kernel_points", self.kernel_points)
    }

    /// Checks a weight tensor `[K, Cin, Cout]`.
    pub(crate) fn check_weights(&self, op: &'static str, weights: &[T], cin: usize, cout: usize) -> Result<()> {
        if cin.checked_mul(cout).and_then(|v| v.checked_mul(self.k())) != Some(weights.len()) {
            return Err(OpsError::new(
                op,
                format!(
                    "weights has {} values, expected [K, Cin, Cout] = [{}, {cin}, {cout}]",
                    weights.len(),
                    self.k()
                ),
            ));
        }
        Ok(())
    }

    /// Checks support features `[Ns, Cin]`.
    pub(crate) fn check_features(&self, op: &'static str, x: &[T], cin: usize) -> Result<()> {
        check_len(op, "features", x, self.support_points.len(), cin)
    }

    /// Checks an output-shaped tensor `[N, Cout]` named `tensor`.
    pub(crate) fn check_out(&self, op: &'static str, tensor: &str, v: &[T], cout: usize) -> Result<()> {
        check_len(op, tensor, v, self.query_points.len(), cout)
    }
}

/// Number of non-zero influences `w[i,k,h]` of a geometry (for flop counts and statistics).
pub fn kpconv_nonzero_influences<T: Float>(g: &KpConvGeometry<T>) -> Result<usize> {
    g.validate("kpconv_nonzero_influences")?;
    let inf = influence::Influence::new(g.kernel_points, g.sigma);
    let mut d2 = vec![T::ZERO; inf.scratch_len()];
    let shadow = g.neighbors.n_support() as u32;
    let mut nnz = 0;
    for (i, q) in g.query_points.iter().enumerate() {
        for &m in g.neighbors.row(i) {
            if m != shadow {
                let s = g.support_points[m as usize];
                let mask = inf.hits([s[0] - q[0], s[1] - q[1], s[2] - q[2]], &mut d2);
                nnz += (0..inf.k()).filter(|&k| mask >> k & 1 == 1 && inf.weight(&d2, k) > T::ZERO).count();
            }
        }
    }
    Ok(nnz)
}

#[cfg(test)]
pub(crate) mod tests;

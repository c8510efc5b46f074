//! Max-pooling over neighbour lists (the shortcut of KPConv's strided blocks): shadow slots read as 0, as
//! in the reference, so a padded row's maximum is at least 0. The backward routes each output gradient to
//! the slot that won (the first one on ties) through the inverse index: no atomics.

use crate::error::{check_len, OpsError, Result};
use crate::neighbors::NeighborList;
use autograd::parallel::split_min_len as min_len;
use autograd::{record_with, Float, Tensor, Var};
use rayon::prelude::*;
use std::sync::Arc;

/// Rows per rayon task.
const ROWS: usize = 256;

/// Max-pool forward: `out[i, c] = max_j x'[nb[i, j], c]` with `x'` = features plus a zero shadow row.
/// Returns the output `[N, C]` and the winning slot `j` of every output (`[N, C]`, for the backward).
#[cfg(test)]
pub(crate) fn max_pool_forward<T: Float>(
    features: &[T],
    channels: usize,
    neighbors: &NeighborList,
) -> Result<(Vec<T>, Vec<u32>)> {
    let (out, arg) = pool(features, channels, neighbors, true)?;
    Ok((out, arg.expect("asked for")))
}

/// The maxima of [`max_pool_forward`], and their slots when `with_slots` (a forward without a tape needs
/// none).
fn pool<T: Float>(
    features: &[T],
    channels: usize,
    neighbors: &NeighborList,
    with_slots: bool,
) -> Result<(Vec<T>, Option<Vec<u32>>)> {
    const OP: &str = "max_pool";
    check_len(OP, "features", features, neighbors.n_support(), channels)?;
    let (n, h, c) = (neighbors.n_query(), neighbors.h(), channels);
    let shadow = neighbors.n_support() as u32;
    let mut out = vec![T::ZERO; n * c];
    let mut arg = with_slots.then(|| vec![0u32; n * c]);
    if c == 0 || h == 0 {
        return Ok((out, arg));
    }
    // The shadow row is all zeros.
    let zeros = vec![T::ZERO; c];
    let row_of = |m: u32| if m == shadow { &zeros[..] } else { &features[m as usize * c..][..c] };
    let blocks = out.par_chunks_mut(ROWS * c).enumerate().with_min_len(min_len());
    // The first slot is taken as it is, the others replace it where strictly greater (ties keep the first
    // slot): select loops without branches, which the compiler vectorises.
    match arg.as_mut() {
        Some(arg) => blocks.zip(arg.par_chunks_mut(ROWS * c)).for_each(|((b, out_blk), arg_blk)| {
            for (r, (o, a)) in out_blk.chunks_exact_mut(c).zip(arg_blk.chunks_exact_mut(c)).enumerate() {
                let row = neighbors.row(b * ROWS + r);
                o.copy_from_slice(row_of(row[0]));
                for (j, &m) in row.iter().enumerate().skip(1) {
                    let j = j as u32;
                    for ((ov, av), &xv) in o.iter_mut().zip(a.iter_mut()).zip(row_of(m)) {
                        // All ones where the slot wins: the slot is blended in with integer masks.
                        let wins = ((xv > *ov) as u32).wrapping_neg();
                        *ov = if xv > *ov { xv } else { *ov };
                        *av ^= (*av ^ j) & wins;
                    }
                }
            }
        }),
        None => blocks.for_each(|(b, out_blk)| {
            for (r, o) in out_blk.chunks_exact_mut(c).enumerate() {
                let row = neighbors.row(b * ROWS + r);
                o.copy_from_slice(row_of(row[0]));
                for &m in &row[1..] {
                    for (ov, &xv) in o.iter_mut().zip(row_of(m)) {
                        *ov = if xv > *ov { xv } else { *ov };
                    }
                }
            }
        }),
    }
    Ok((out, arg))
}

/// Max-pool backward: `dx[m, c]` = sum of `grad_out[i, c]` over the slots `(i, j)` reading support `m`
/// whose slot `j` won output `(i, c)`; a winning shadow slot's gradient is dropped.
pub(crate) fn max_pool_backward<T: Float>(
    grad_out: &[T],
    argmax: &[u32],
    channels: usize,
    neighbors: &NeighborList,
) -> Result<Vec<T>> {
    const OP: &str = "max_pool_backward";
    let (n, h, c) = (neighbors.n_query(), neighbors.h(), channels);
    check_len(OP, "grad_out", grad_out, n, c)?;
    check_len(OP, "argmax", argmax, n, c)?;
    if let Some(p) = argmax.iter().position(|&a| a as usize >= h.max(1)) {
        return Err(OpsError::new(
            OP,
            format!("argmax[{}] = {} is not a slot of the {h}-slot neighbour list", p, argmax[p]),
        ));
    }
    let mut dx = vec![T::ZERO; neighbors.n_support() * c];
    if c == 0 {
        return Ok(dx);
    }
    let inv = neighbors.inverse();
    dx.par_chunks_mut(ROWS * c).enumerate().with_min_len(min_len()).for_each(|(b, blk)| {
        for (r, d) in blk.chunks_exact_mut(c).enumerate() {
            for &slot in inv.slots_of(b * ROWS + r) {
                let (i, j) = (slot as usize / h, (slot as usize % h) as u32);
                let a = &argmax[i * c..][..c];
                let g = &grad_out[i * c..][..c];
                for ((dv, &av), &gv) in d.iter_mut().zip(a).zip(g) {
                    if av == j {
                        *dv += gv;
                    }
                }
            }
        }
    });
    Ok(dx)
}

/// Max-pool as a differentiable op: `features` `[Ns, C]` over `neighbors` `[N, H]` -> `[N, C]`.
pub fn max_pool<T: Float>(features: &Var<T>, neighbors: &Arc<NeighborList>) -> autograd::Result<Var<T>> {
    let c = match features.shape() {
        [_, c] => *c,
        s => return Err(autograd::Error::new("max_pool", format!("features must be [Ns, C], got shape {s:?}"))),
    };
    // A constant input is never recorded (in particular under `no_grad`): no slots to keep.
    let (out, argmax) = pool(features.value().data(), c, neighbors, features.requires_grad())?;
    let out = Tensor::new(out, &[neighbors.n_query(), c])?;
    record_with("max_pool", &[features], out, |_| {
        let argmax = argmax.expect("the slots are kept when the op is recorded");
        let nb = neighbors.clone();
        let x_shape = features.shape().to_vec();
        move |g, _| {
            let dx = max_pool_backward(g.data(), &argmax, c, &nb).expect("argmax and grad_out shaped by the forward");
            vec![Some(Tensor::new(dx, &x_shape).expect("dx has the features' shape"))]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn list() -> NeighborList {
        // 3 queries x 3 slots over 4 supports (shadow = 4).
        NeighborList::new(vec![0, 1, 2, 3, 4, 4, 2, 0, 3], 3, 4, 3).unwrap()
    }

    #[test]
    fn forward_takes_the_max_with_zero_shadow_and_first_slot_on_ties() {
        let x = [1.0, -5.0, 3.0, -2.0, -1.0, 7.0, -4.0, -3.0];
        let (out, arg) = max_pool_forward(&x, 2, &list()).unwrap();
        // Query 0 over supports 0,1,2: col 0 max(1,3,-1) = 3 (slot 1), col 1 max(-5,-2,7) = 7 (slot 2).
        // Query 1 over support 3 and two shadows: max(-4, 0) = 0 (slot 1, first shadow), max(-3, 0) = 0.
        // Query 2 over 2,0,3: max(-1,1,-4) = 1 (slot 1); max(7,-5,-3) = 7 (slot 0).
        assert_eq!(out, vec![3.0, 7.0, 0.0, 0.0, 1.0, 7.0]);
        assert_eq!(arg, vec![1, 2, 1, 1, 1, 0]);
        let (_, arg) = max_pool_forward(&[2.0, 2.0, 2.0, 2.0], 1, &list()).unwrap();
        assert_eq!(arg[0], 0, "ties go to the first slot");
        // Without a tape the maxima are the same and no slots are kept.
        let (maxima, slots) = pool(&x, 2, &list(), false).unwrap();
        assert_eq!((maxima, slots), (out, None));
        let taped = max_pool(&Var::constant(Tensor::new(x.to_vec(), &[4, 2]).unwrap()), &Arc::new(list())).unwrap();
        assert_eq!(taped.value().data(), &[3.0, 7.0, 0.0, 0.0, 1.0, 7.0]);
    }

    #[test]
    fn backward_routes_gradients_to_the_winners() {
        let x = [1.0, -5.0, 3.0, -2.0, -1.0, 7.0, -4.0, -3.0];
        let (_, arg) = max_pool_forward(&x, 2, &list()).unwrap();
        let g = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0];
        let dx = max_pool_backward(&g, &arg, 2, &list()).unwrap();
        // support 0 wins (q2, c0); support 1 wins (q0, c0); support 2 wins (q0, c1) and (q2, c1); shadow
        // wins of query 1 are dropped.
        assert_eq!(dx, vec![50.0, 0.0, 10.0, 0.0, 0.0, 80.0, 0.0, 0.0]);
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(max_pool_forward(&[1.0; 7], 2, &list()).unwrap_err().message().contains("features has 7"));
        assert!(max_pool_backward(&[1.0; 6], &[5; 6], 2, &list()).unwrap_err().message().contains("argmax[0] = 5"));
        assert!(max_pool_backward(&[1.0; 5], &[0; 6], 2, &list()).is_err());
    }

    #[test]
    fn max_pool_gradients() {
        // Values at least 0.05 from 0 and (almost surely) 1e-6 apart: no ties within the finite-difference
        // step; rows with shadow slots and all-negative real values take the shadow's 0 (zero gradient).
        let full = crate::kpconv::tests::case(80, 50, 7, 41).nb;
        // Every fifth row keeps only 2 real neighbours: shadow slots take part in the max.
        let mut idx = full.indices().to_vec();
        for i in (0..50).step_by(5) {
            idx[i * 7 + 2..i * 7 + 7].fill(80);
        }
        let nb = Arc::new(NeighborList::new(idx, 50, 80, 7).unwrap());
        let inputs = vec![autograd::gradcheck::away_from_zero(&[80, 3], 1.0, 0.05, 5)];
        let r = autograd::check_op!("max_pool", inputs, |v| max_pool(&v[0], &nb)).unwrap();
        assert_eq!(r.compared, 240);
        let wide = Arc::new(crate::kpconv::tests::case(3000, 1000, 12, 42).nb);
        let big = vec![autograd::gradcheck::away_from_zero(&[3000, 16], 1.0, 0.05, 6)];
        let opts = autograd::gradcheck::Options { fast: Some(true), ..Default::default() };
        let r = autograd::gradcheck::gradcheck("max_pool (fast)", |v| max_pool(&v[0], &wide), &big, &opts).unwrap();
        assert!(r.fast);
    }

    #[test]
    fn max_pool_op_rejects_bad_shapes() {
        let nb = Arc::new(list());
        let x = Var::constant(Tensor::<f64>::zeros(&[4]));
        assert!(max_pool(&x, &nb).unwrap_err().to_string().contains("[Ns, C]"));
        let x = Var::constant(Tensor::<f64>::zeros(&[5, 2]));
        assert!(max_pool(&x, &nb).unwrap_err().to_string().contains("features has 10 values"));
    }
}

//! Nearest upsampling: each fine point takes the features of its nearest coarse point (column 0 of
//! `upsamples[l]`); a shadow entry gives zeros. The backward sums each coarse row's readers through the
//! inverse index.

use crate::error::{check_len, OpsError, Result};
use crate::neighbors::NeighborList;
use autograd::parallel::split_min_len as min_len;
use autograd::{record_with, Float, Tensor, Var};
use rayon::prelude::*;
use std::sync::Arc;

/// Rows per rayon task.
const ROWS: usize = 256;

fn check_list(op: &'static str, up: &NeighborList) -> Result<()> {
    if up.h() == 0 {
        return Err(OpsError::new(op, "upsamples has 0 columns; column 0 (the nearest point) is read"));
    }
    Ok(())
}

/// Nearest-upsample forward: `out[r] = x[up[rows[r], 0]]` (`[rows, C]`; every fine point in order when
/// `rows` is `None`), zeros for a shadow entry.
pub(crate) fn nearest_upsample_forward<T: Float>(
    features: &[T],
    channels: usize,
    upsamples: &NeighborList,
    rows: Option<&[u32]>,
) -> Result<Vec<T>> {
    const OP: &str = "nearest_upsample";
    check_list(OP, upsamples)?;
    check_len(OP, "features", features, upsamples.n_support(), channels)?;
    if let Some(&bad) = rows.and_then(|r| r.iter().find(|&&i| i as usize >= upsamples.n_query())) {
        return Err(OpsError::new(OP, format!("row {bad} asked of {} fine points", upsamples.n_query())));
    }
    let c = channels;
    let n_out = rows.map_or(upsamples.n_query(), <[u32]>::len);
    let mut out = vec![T::ZERO; n_out * c];
    if c == 0 {
        return Ok(out);
    }
    let shadow = upsamples.n_support() as u32;
    out.par_chunks_mut(ROWS * c).enumerate().with_min_len(min_len()).for_each(|(b, blk)| {
        for (r, o) in blk.chunks_exact_mut(c).enumerate() {
            let i = b * ROWS + r;
            let m = upsamples.row(rows.map_or(i, |rs| rs[i] as usize))[0];
            if m != shadow {
                o.copy_from_slice(&features[m as usize * c..][..c]);
            }
        }
    });
    Ok(out)
}

/// Nearest upsampling off the tape, of the fine points `rows` alone when given (`[rows.len(), C]`, row r
/// the upsampled row `rows[r]`), else of all: inference computes a layer's last products on the points
/// that need them.
pub fn nearest_upsample_rows<T: Float>(
    features: &Tensor<T>,
    upsamples: &NeighborList,
    rows: Option<&[u32]>,
) -> autograd::Result<Tensor<T>> {
    upsample_tensor("nearest_upsample_rows", features, upsamples, rows)
}

/// The forward of both entry points on a `[N_coarse, C]` tensor, its shape checked under the name `op`.
fn upsample_tensor<T: Float>(
    op: &'static str,
    features: &Tensor<T>,
    upsamples: &NeighborList,
    rows: Option<&[u32]>,
) -> autograd::Result<Tensor<T>> {
    let c = match features.shape() {
        [_, c] => *c,
        s => return Err(autograd::Error::new(op, format!("features must be [N_coarse, C], got shape {s:?}"))),
    };
    let out = nearest_upsample_forward(features.data(), c, upsamples, rows)?;
    Tensor::new(out, &[rows.map_or(upsamples.n_query(), <[u32]>::len), c])
}

/// Nearest-upsample backward: `dx[m] = sum of grad_out[i]` over the fine points `i` whose nearest coarse
/// point is `m` (ascending `i`), `[N_coarse, C]`.
pub(crate) fn nearest_upsample_backward<T: Float>(
    grad_out: &[T],
    channels: usize,
    upsamples: &NeighborList,
) -> Result<Vec<T>> {
    const OP: &str = "nearest_upsample_backward";
    check_list(OP, upsamples)?;
    check_len(OP, "grad_out", grad_out, upsamples.n_query(), channels)?;
    let (c, h) = (channels, upsamples.h());
    let mut dx = vec![T::ZERO; upsamples.n_support() * c];
    if c == 0 {
        return Ok(dx);
    }
    let inv = upsamples.inverse();
    dx.par_chunks_mut(ROWS * c).enumerate().with_min_len(min_len()).for_each(|(b, blk)| {
        for (r, d) in blk.chunks_exact_mut(c).enumerate() {
            for &slot in inv.slots_of(b * ROWS + r) {
                let slot = slot as usize;
                if slot.is_multiple_of(h) {
                    let g = &grad_out[slot / h * c..][..c];
                    d.iter_mut().zip(g).for_each(|(dv, &gv)| *dv += gv);
                }
            }
        }
    });
    Ok(dx)
}

/// Nearest upsampling as a differentiable op: coarse `features` `[N_coarse, C]` -> `[N_fine, C]` through
/// column 0 of `upsamples` (`[N_fine, H]` over the coarse points).
pub fn nearest_upsample<T: Float>(features: &Var<T>, upsamples: &Arc<NeighborList>) -> autograd::Result<Var<T>> {
    let out = upsample_tensor("nearest_upsample", features.value(), upsamples, None)?;
    let c = out.shape()[1];
    record_with("nearest_upsample", &[features], out, |_| {
        let up = upsamples.clone();
        let x_shape = features.shape().to_vec();
        move |g, _| {
            let dx = nearest_upsample_backward(g.data(), c, &up).expect("grad_out shaped by the forward");
            vec![Some(Tensor::new(dx, &x_shape).expect("dx has the features' shape"))]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_gathers_rows_and_backward_sums_them() {
        // 4 fine points over 2 coarse ones (shadow = 2), two columns (only column 0 counts).
        let up = NeighborList::new(vec![1, 0, 0, 1, 2, 2, 1, 2], 4, 2, 2).unwrap();
        let x = [1.0, 2.0, 3.0, 4.0];
        let out = nearest_upsample_forward(&x, 2, &up, None).unwrap();
        assert_eq!(out, vec![3.0, 4.0, 1.0, 2.0, 0.0, 0.0, 3.0, 4.0]);
        let g = [1.0, 10.0, 100.0, 1000.0, 5.0, 5.0, 2.0, 20.0];
        let dx = nearest_upsample_backward(&g, 2, &up).unwrap();
        assert_eq!(dx, vec![100.0, 1000.0, 3.0, 30.0]);
        let picked = nearest_upsample_rows(&Tensor::new(x.to_vec(), &[2, 2]).unwrap(), &up, Some(&[3, 2, 0])).unwrap();
        assert_eq!((picked.shape(), picked.data()), (&[3, 2][..], &[3.0, 4.0, 0.0, 0.0, 3.0, 4.0][..]));
        let e = nearest_upsample_rows(&Tensor::new(x.to_vec(), &[2, 2]).unwrap(), &up, Some(&[4])).unwrap_err();
        assert!(e.to_string().contains("row 4 asked of 4 fine points"), "{e}");
    }

    #[test]
    fn bad_shapes_are_errors() {
        let up = NeighborList::new(vec![0, 1], 2, 2, 1).unwrap();
        assert!(nearest_upsample_forward(&[1.0; 3], 2, &up, None).unwrap_err().message().contains("features has 3"));
        assert!(nearest_upsample_backward(&[1.0; 3], 2, &up).is_err());
        let empty = NeighborList::new(vec![], 2, 2, 0).unwrap();
        assert!(nearest_upsample_forward(&[1.0; 4], 2, &empty, None).is_err());
    }

    #[test]
    fn nearest_upsample_gradients() {
        // Fine points over a coarse layer, with a shadow entry or two so that zero rows are exercised.
        let mut idx: Vec<u32> = (0..70u32).map(|i| (i * 7) % 25).collect();
        idx[3] = 25;
        idx[40] = 25;
        let up = Arc::new(NeighborList::new(idx, 70, 25, 1).unwrap());
        let inputs = vec![autograd::gradcheck::uniform(&[25, 4], -1.0, 1.0, 9)];
        let r = autograd::check_op!("nearest_upsample", inputs, |v| nearest_upsample(&v[0], &up)).unwrap();
        assert_eq!(r.compared, 100);
        let big_idx: Vec<u32> = (0..20_000u32).map(|i| (i * 2654435761u32) % 5000).collect();
        let big = Arc::new(NeighborList::new(big_idx, 20_000, 5000, 1).unwrap());
        let opts = autograd::gradcheck::Options { fast: Some(true), ..Default::default() };
        let x = vec![autograd::gradcheck::uniform(&[5000, 8], -1.0, 1.0, 10)];
        let r = autograd::gradcheck::gradcheck("nearest_upsample (fast)", |v| nearest_upsample(&v[0], &big), &x, &opts)
            .unwrap();
        assert!(r.fast);
    }
}

//! Nearest upsampling: each fine point takes the features of its nearest coarse point (column 0 of
//! `upsamples[l]`); a shadow entry gives zeros. The backward sums each coarse row's readers through the
//! inverse index.

use crate::error::{check_len, OpsError, Result};
use crate::neighbors::NeighborList;
use autograd::Float;
use rayon::prelude::*;

/// Rows per rayon task.
const ROWS: usize = 256;

fn check_list(op: &'static str, up: &NeighborList) -> Result<()> {
    if up.h() == 0 {
        return Err(OpsError::new(op, "upsamples has 0 columns; column 0 (the nearest point) is read"));
    }
    Ok(())
}

/// Nearest-upsample forward: `out[i] = x[up[i, 0]]` (`[N_fine, C]`), zeros for a shadow entry.
pub fn nearest_upsample_forward<T: Float>(features: &[T], channels: usize, upsamples: &NeighborList) -> Result<Vec<T>> {
    const OP: &str = "nearest_upsample";
    check_list(OP, upsamples)?;
    check_len(OP, "features", features, upsamples.n_support(), channels)?;
    let c = channels;
    let mut out = vec![T::ZERO; upsamples.n_query() * c];
    if c == 0 {
        return Ok(out);
    }
    let shadow = upsamples.n_support() as u32;
    out.par_chunks_mut(ROWS * c).enumerate().for_each(|(b, blk)| {
        for (r, o) in blk.chunks_exact_mut(c).enumerate() {
            let m = upsamples.row(b * ROWS + r)[0];
            if m != shadow {
                o.copy_from_slice(&features[m as usize * c..][..c]);
            }
        }
    });
    Ok(out)
}

/// Nearest-upsample backward: `dx[m] = sum of grad_out[i]` over the fine points `i` whose nearest coarse
/// point is `m` (ascending `i`), `[N_coarse, C]`.
pub fn nearest_upsample_backward<T: Float>(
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
    dx.par_chunks_mut(ROWS * c).enumerate().for_each(|(b, blk)| {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_gathers_rows_and_backward_sums_them() {
        // 4 fine points over 2 coarse ones (shadow = 2), two columns (only column 0 counts).
        let up = NeighborList::new(vec![1, 0, 0, 1, 2, 2, 1, 2], 4, 2, 2).unwrap();
        let x = [1.0, 2.0, 3.0, 4.0];
        let out = nearest_upsample_forward(&x, 2, &up).unwrap();
        assert_eq!(out, vec![3.0, 4.0, 1.0, 2.0, 0.0, 0.0, 3.0, 4.0]);
        let g = [1.0, 10.0, 100.0, 1000.0, 5.0, 5.0, 2.0, 20.0];
        let dx = nearest_upsample_backward(&g, 2, &up).unwrap();
        assert_eq!(dx, vec![100.0, 1000.0, 3.0, 30.0]);
    }

    #[test]
    fn bad_shapes_are_errors() {
        let up = NeighborList::new(vec![0, 1], 2, 2, 1).unwrap();
        assert!(nearest_upsample_forward(&[1.0; 3], 2, &up).unwrap_err().message.contains("features has 3"));
        assert!(nearest_upsample_backward(&[1.0; 3], 2, &up).is_err());
        let empty = NeighborList::new(vec![], 2, 2, 0).unwrap();
        assert!(nearest_upsample_forward(&[1.0; 4], 2, &empty).is_err());
    }
}

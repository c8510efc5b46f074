//! NumPy-style broadcasting for the binary ops, and [`sum_to_shape`], the one place where a broadcast
//! gradient is reduced back to the shape of the input it came from.

use crate::element::Float;
use crate::parallel;
use crate::tensor::{numel, Tensor};

/// The broadcast shape of `a` and `b` (NumPy rules: align trailing dims; each pair equal or one of them 1).
pub(crate) fn broadcast_shape(a: &[usize], b: &[usize]) -> Option<Vec<usize>> {
    let rank = a.len().max(b.len());
    let mut out = vec![0; rank];
    for i in 0..rank {
        let da = if i + a.len() >= rank { a[i + a.len() - rank] } else { 1 };
        let db = if i + b.len() >= rank { b[i + b.len() - rank] } else { 1 };
        out[i] = match (da, db) {
            (x, y) if x == y => x,
            (1, y) => y,
            (x, 1) => x,
            _ => return None,
        };
    }
    Some(out)
}

/// Strides of `shape` read inside `out` (row-major; 0 along broadcast dims; `shape` aligned right).
fn strides_in(shape: &[usize], out: &[usize]) -> Vec<usize> {
    let pad = out.len() - shape.len();
    let mut strides = vec![0; out.len()];
    let mut s = 1;
    for i in (0..shape.len()).rev() {
        strides[pad + i] = if shape[i] == 1 { 0 } else { s };
        s *= shape[i];
    }
    strides
}

/// `out = f(a, b)` broadcast to `out_shape` (which must be the broadcast shape of the two).
pub(crate) fn zip_broadcast<T: Float>(
    a: &Tensor<T>,
    b: &Tensor<T>,
    out_shape: &[usize],
    f: impl Fn(T, T) -> T + Sync,
) -> Tensor<T> {
    if a.shape() == b.shape() {
        return a.zip_map(b, f);
    }
    let n = numel(out_shape);
    if n == 0 {
        return Tensor::zeros(out_shape);
    }
    let (ad, bd) = (a.data(), b.data());
    if b.numel() == 1 && a.shape() == out_shape {
        let bv = bd[0];
        return a.map(|x| f(x, bv));
    }
    if a.numel() == 1 && b.shape() == out_shape {
        let av = ad[0];
        return b.map(|y| f(av, y));
    }
    let rank = out_shape.len();
    let sa = strides_in(a.shape(), out_shape);
    let sb = strides_in(b.shape(), out_shape);
    let inner = out_shape[rank - 1];
    let mut out = vec![T::ZERO; n];
    parallel::for_each_row(&mut out, inner, |row, o| {
        // Offsets of this row's start in a and b, from the multi-index of the row.
        let (mut oa, mut ob, mut rem) = (0usize, 0usize, row);
        for d in (0..rank - 1).rev() {
            let idx = rem % out_shape[d];
            rem /= out_shape[d];
            oa += idx * sa[d];
            ob += idx * sb[d];
        }
        let (ia, ib) = (sa[rank - 1], sb[rank - 1]);
        for (j, o) in o.iter_mut().enumerate() {
            *o = f(ad[oa + j * ia], bd[ob + j * ib]);
        }
    });
    Tensor::from_vec(out, out_shape)
}

/// Sums `g` (of a broadcast shape) back down to `shape`: the gradient of broadcasting `shape` up to
/// `g.shape()`. Deterministic: row blocks are summed in a fixed order.
pub(crate) fn sum_to_shape<T: Float>(g: &Tensor<T>, shape: &[usize]) -> Tensor<T> {
    if g.shape() == shape {
        return g.clone();
    }
    let out_shape = g.shape();
    let rank = out_shape.len();
    let pad = rank - shape.len();
    let padded: Vec<usize> = std::iter::repeat_n(1, pad).chain(shape.iter().copied()).collect();
    if numel(shape) == 1 {
        return Tensor::from_vec(vec![parallel::sum(g.data())], shape);
    }
    // Leading dims reduced, trailing dims kept (the bias pattern [M, N] -> [N]): column sums.
    let first_kept = padded.iter().position(|&d| d != 1).unwrap_or(rank);
    if padded[first_kept..] == out_shape[first_kept..] {
        let cols = numel(&out_shape[first_kept..]);
        let rows = g.numel() / cols.max(1);
        return Tensor::from_vec(parallel::column_sums(g.data(), rows, cols), shape);
    }
    // Trailing dims reduced, leading dims kept (the [M, N] -> [M, 1] pattern): row sums.
    let last_kept = padded.iter().rposition(|&d| d != 1).map_or(0, |p| p + 1);
    if padded[..last_kept] == out_shape[..last_kept] && padded[last_kept..].iter().all(|&d| d == 1) {
        let row_len = numel(&out_shape[last_kept..]);
        let rows = g.numel() / row_len.max(1);
        let gd = g.data();
        let sums =
            parallel::map_index(rows, |r| gd[r * row_len..(r + 1) * row_len].iter().fold(T::ZERO, |s, &v| s + v));
        return Tensor::from_vec(sums, shape);
    }
    // General case (mixed patterns, small in practice): one sequential pass in row-major order.
    let strides = strides_in(&padded, out_shape);
    let mut out = vec![T::ZERO; numel(shape)];
    let mut idx = vec![0usize; rank];
    for &v in g.data() {
        let off: usize = idx.iter().zip(&strides).map(|(i, s)| i * s).sum();
        out[off] += v;
        for d in (0..rank).rev() {
            idx[d] += 1;
            if idx[d] < out_shape[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    Tensor::from_vec(out, shape)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broadcast_rules() {
        assert_eq!(broadcast_shape(&[3, 4], &[4]), Some(vec![3, 4]));
        assert_eq!(broadcast_shape(&[3, 1], &[1, 4]), Some(vec![3, 4]));
        assert_eq!(broadcast_shape(&[], &[2, 2]), Some(vec![2, 2]));
        assert_eq!(broadcast_shape(&[3, 4], &[3]), None);
    }

    #[test]
    fn sum_to_shape_every_pattern() {
        let g = Tensor::<f64>::from_fn(&[2, 3, 4], |i| i as f64);
        let total: f64 = (0..24).map(|i| i as f64).sum();
        assert_eq!(sum_to_shape(&g, &[]).data(), &[total]);
        let cols = sum_to_shape(&g, &[4]);
        assert_eq!(cols.data(), &[60.0, 66.0, 72.0, 78.0]);
        let rows = sum_to_shape(&g, &[2, 1, 1]);
        assert_eq!(rows.data(), &[66.0, 210.0]);
        // Mixed: keep dims 0 and 2.
        let mixed = sum_to_shape(&g, &[2, 1, 4]);
        assert_eq!(mixed.data(), &[12.0, 15.0, 18.0, 21.0, 48.0, 51.0, 54.0, 57.0]);
    }
}

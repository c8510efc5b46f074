//! Shape ops: reshape, concat along an axis, narrow (a slice along an axis) and split.

use super::reduce::split_axis;
use crate::element::Float;
use crate::error::{Error, Result};
use crate::tensor::{numel, Tensor};
use crate::var::{record, Var};

/// Copies `len * inner` elements per outer index from `src` (axis length `src_len`, starting at `start`)
/// into `dst` (axis length `dst_len`, starting at `dst_start`).
#[allow(clippy::too_many_arguments)]
fn copy_blocks<T: Float>(
    src: &[T],
    src_len: usize,
    start: usize,
    dst: &mut [T],
    dst_len: usize,
    dst_start: usize,
    len: usize,
    outer: usize,
    inner: usize,
) {
    debug_assert_eq!(dst.len(), outer * dst_len * inner);
    // Rows of the destination in parallel (each owned by one task): a copy of many short runs is
    // bound by the calls and the memory, not by arithmetic.
    crate::parallel::for_each_row(dst, dst_len * inner, |o, row| {
        let s = (o * src_len + start) * inner;
        row[dst_start * inner..(dst_start + len) * inner].copy_from_slice(&src[s..s + len * inner]);
    });
}

impl<T: Float> Var<T> {
    /// The same values under another shape with as many elements.
    pub fn reshape(&self, shape: &[usize]) -> Result<Var<T>> {
        let y = self.value().reshape(shape)?;
        let in_shape = self.shape().to_vec();
        record("reshape", &[self], y, move |g, _| vec![Some(g.reshape(&in_shape).expect("reshape back"))])
    }

    /// Elements `start..start + len` along `axis`.
    pub fn narrow(&self, axis: usize, start: usize, len: usize) -> Result<Var<T>> {
        let (outer, n, inner) = split_axis("narrow", self.shape(), axis)?;
        if start + len > n {
            return Err(Error::new(
                "narrow",
                format!("range {start}..{} out of bounds for axis {axis} of shape {:?}", start + len, self.shape()),
            ));
        }
        let mut shape = self.shape().to_vec();
        shape[axis] = len;
        let mut out = vec![T::ZERO; numel(&shape)];
        copy_blocks(self.value().data(), n, start, &mut out, len, 0, len, outer, inner);
        let in_shape = self.shape().to_vec();
        record("narrow", &[self], Tensor::from_vec(out, &shape), move |g, _| {
            let mut dx = vec![T::ZERO; numel(&in_shape)];
            copy_blocks(g.data(), len, 0, &mut dx, n, start, len, outer, inner);
            vec![Some(Tensor::from_vec(dx, &in_shape))]
        })
    }

    /// Splits along `axis` into consecutive pieces of the given sizes (which must add up to its length).
    pub fn split(&self, axis: usize, sizes: &[usize]) -> Result<Vec<Var<T>>> {
        let (_, n, _) = split_axis("split", self.shape(), axis)?;
        if sizes.iter().sum::<usize>() != n {
            return Err(Error::new(
                "split",
                format!("sizes {sizes:?} do not add up to axis {axis} of shape {:?}", self.shape()),
            ));
        }
        let mut start = 0;
        sizes
            .iter()
            .map(|&len| {
                let piece = self.narrow(axis, start, len);
                start += len;
                piece
            })
            .collect()
    }
}

/// Concatenates along `axis`; all other dimensions must agree.
pub fn concat<T: Float>(inputs: &[&Var<T>], axis: usize) -> Result<Var<T>> {
    let first = inputs.first().ok_or_else(|| Error::new("concat", "no inputs"))?;
    let (outer, _, inner) = split_axis("concat", first.shape(), axis)?;
    let mut lens = Vec::with_capacity(inputs.len());
    for v in inputs {
        let ok = v.shape().len() == first.shape().len()
            && v.shape().iter().zip(first.shape()).enumerate().all(|(d, (a, b))| d == axis || a == b);
        if !ok {
            return Err(Error::new(
                "concat",
                format!("along axis {axis}: shape {:?} does not match {:?}", v.shape(), first.shape()),
            ));
        }
        lens.push(v.shape()[axis]);
    }
    let total: usize = lens.iter().sum();
    let mut shape = first.shape().to_vec();
    shape[axis] = total;
    let mut out = vec![T::ZERO; numel(&shape)];
    let mut at = 0;
    for (v, &len) in inputs.iter().zip(&lens) {
        copy_blocks(v.value().data(), len, 0, &mut out, total, at, len, outer, inner);
        at += len;
    }
    let shapes: Vec<Vec<usize>> = inputs.iter().map(|v| v.shape().to_vec()).collect();
    record("concat", inputs, Tensor::from_vec(out, &shape), move |g, needs| {
        let mut at = 0;
        shapes
            .iter()
            .zip(&lens)
            .zip(needs)
            .map(|((s, &len), &need)| {
                let piece = need.then(|| {
                    let mut d = vec![T::ZERO; numel(s)];
                    copy_blocks(g.data(), total, at, &mut d, len, 0, len, outer, inner);
                    Tensor::from_vec(d, s)
                });
                at += len;
                piece
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::concat;
    use crate::check_op;
    use crate::gradcheck::uniform;

    #[test]
    fn reshape_narrow_split() {
        check_op!("reshape", vec![uniform(&[3, 4], -1.0, 1.0, 1)], |v| v[0].reshape(&[2, 6])).unwrap();
        for axis in 0..3 {
            check_op!("narrow", vec![uniform(&[3, 4, 5], -1.0, 1.0, 2)], |v| v[0].narrow(axis, 1, 2)).unwrap();
        }
        // Every piece of a split used with a different weight, so a mix-up of pieces shows.
        check_op!("split", vec![uniform(&[3, 7], -1.0, 1.0, 3)], |v| {
            let p = v[0].split(1, &[2, 4, 1])?;
            p[0].sum().mul_scalar(2.0).add(&p[1].square().sum())?.add(&p[2].sum().mul_scalar(-3.0))
        })
        .unwrap();
    }

    #[test]
    fn concat_along_each_axis() {
        check_op!("concat", vec![uniform(&[2, 3], -1.0, 1.0, 4), uniform(&[2, 5], -1.0, 1.0, 5)], |v| concat(
            &[&v[0], &v[1]],
            1
        ))
        .unwrap();
        check_op!(
            "concat",
            vec![uniform(&[2, 3], -1.0, 1.0, 6), uniform(&[4, 3], -1.0, 1.0, 7), uniform(&[1, 3], -1.0, 1.0, 8)],
            |v| concat(&[&v[0], &v[1], &v[2]], 0)
        )
        .unwrap();
    }

    #[test]
    fn shape_errors() {
        use crate::{Tensor, Var};
        let a = Var::constant(Tensor::<f64>::zeros(&[2, 3]));
        let b = Var::constant(Tensor::<f64>::zeros(&[3, 3]));
        assert!(concat(&[&a, &b], 1).unwrap_err().to_string().contains("[3, 3]"));
        assert!(a.narrow(1, 2, 2).is_err());
        assert!(a.reshape(&[4]).unwrap_err().to_string().contains("reshape"));
        assert!(a.split(1, &[1, 1]).is_err());
    }
}

//! Reductions: sum and mean over everything or over one axis, and max over an axis (argmax saved).

use crate::element::Float;
use crate::error::{Error, Result};
use crate::parallel;
use crate::tensor::{numel, Tensor};
use crate::var::{record, record_with, Var};

/// Splits `shape` around `axis` into (outer, axis length, inner) element counts.
pub(crate) fn split_axis(op: &str, shape: &[usize], axis: usize) -> Result<(usize, usize, usize)> {
    if axis >= shape.len() {
        return Err(Error::new(op, format!("axis {axis} out of range for shape {shape:?}")));
    }
    Ok((numel(&shape[..axis]), shape[axis], numel(&shape[axis + 1..])))
}

/// The shape after reducing `axis` (kept as 1 with `keepdim`).
fn reduced_shape(shape: &[usize], axis: usize, keepdim: bool) -> Vec<usize> {
    let mut s = shape.to_vec();
    if keepdim {
        s[axis] = 1;
    } else {
        s.remove(axis);
    }
    s
}

/// out[o, i] = sum_a x[o, a, i], each output summed by one task in a fixed order.
fn axis_sum<T: Float>(x: &[T], outer: usize, len: usize, inner: usize) -> Vec<T> {
    if outer == 1 {
        return parallel::column_sums(x, len, inner);
    }
    let mut out = vec![T::ZERO; outer * inner];
    parallel::for_each_row(&mut out, inner, |o, row| {
        for a in 0..len {
            let src = &x[(o * len + a) * inner..(o * len + a + 1) * inner];
            for (r, &v) in row.iter_mut().zip(src) {
                *r += v;
            }
        }
    });
    out
}

/// Repeats g[o, i] along a new axis of length `len`: the adjoint of [`axis_sum`].
fn axis_expand<T: Float>(g: &[T], outer: usize, len: usize, inner: usize, scale: T) -> Vec<T> {
    let mut out = vec![T::ZERO; outer * len * inner];
    if inner == 0 {
        return out;
    }
    parallel::for_each_row(&mut out, inner, |r, row| {
        let o = r / len.max(1);
        for (d, &v) in row.iter_mut().zip(&g[o * inner..(o + 1) * inner]) {
            *d = v * scale;
        }
    });
    out
}

fn sum_axis_impl<T: Float>(op: &'static str, x: &Var<T>, axis: usize, keepdim: bool, mean: bool) -> Result<Var<T>> {
    let (outer, len, inner) = split_axis(op, x.shape(), axis)?;
    let scale = if mean { T::from_f64(1.0 / len.max(1) as f64) } else { T::ONE };
    let mut s = axis_sum(x.value().data(), outer, len, inner);
    if mean {
        s.iter_mut().for_each(|v| *v *= scale);
    }
    let y = Tensor::from_vec(s, &reduced_shape(x.shape(), axis, keepdim));
    let in_shape = x.shape().to_vec();
    record(op, &[x], y, move |g, _| {
        vec![Some(Tensor::from_vec(axis_expand(g.data(), outer, len, inner, scale), &in_shape))]
    })
}

impl<T: Float> Var<T> {
    /// Sum of all elements, as a scalar (shape `[]`).
    pub fn sum(&self) -> Var<T> {
        let y = Tensor::scalar(parallel::sum(self.value().data()));
        let shape = self.shape().to_vec();
        record("sum", &[self], y, move |g, _| vec![Some(Tensor::full(&shape, g.data()[0]))]).expect("sum: one input")
    }

    /// Mean of all elements, as a scalar (0 elements give NaN, as 0/0).
    pub fn mean(&self) -> Var<T> {
        let n = self.value().numel();
        self.sum().mul_scalar(1.0 / n as f64)
    }

    /// Sum over `axis` (kept as length 1 when `keepdim`).
    pub fn sum_axis(&self, axis: usize, keepdim: bool) -> Result<Var<T>> {
        sum_axis_impl("sum_axis", self, axis, keepdim, false)
    }

    /// Mean over `axis` (kept as length 1 when `keepdim`).
    pub fn mean_axis(&self, axis: usize, keepdim: bool) -> Result<Var<T>> {
        sum_axis_impl("mean_axis", self, axis, keepdim, true)
    }

    /// Maximum over `axis`, with the gradient routed to the arg-max. **Ties:** the first (lowest index)
    /// maximal element wins and takes the whole gradient; NaN never compares greater, so it is skipped
    /// unless it comes first. An empty axis is an error.
    pub fn max_axis(&self, axis: usize, keepdim: bool) -> Result<Var<T>> {
        Ok(self.max_axis_with_argmax(axis, keepdim)?.0)
    }

    /// [`Var::max_axis`] plus the arg-max indices (along `axis`, one per output element).
    pub(crate) fn max_axis_with_argmax(&self, axis: usize, keepdim: bool) -> Result<(Var<T>, Vec<usize>)> {
        let (outer, len, inner) = split_axis("max_axis", self.shape(), axis)?;
        if len == 0 {
            return Err(Error::new("max_axis", format!("axis {axis} of shape {:?} is empty", self.shape())));
        }
        let x = self.value().data();
        let arg = parallel::map_index(outer * inner, |oi| {
            let (o, i) = (oi / inner, oi % inner);
            let mut best = 0;
            let mut bv = x[o * len * inner + i];
            for a in 1..len {
                let v = x[(o * len + a) * inner + i];
                if v > bv {
                    bv = v;
                    best = a;
                }
            }
            best
        });
        let vals: Vec<T> =
            arg.iter().enumerate().map(|(oi, &a)| x[((oi / inner) * len + a) * inner + oi % inner]).collect();
        let y = Tensor::from_vec(vals, &reduced_shape(self.shape(), axis, keepdim));
        let v = record_with("max_axis", &[self], y, |_| {
            let in_shape = self.shape().to_vec();
            let saved = arg.clone();
            move |g, _| {
                let mut dx = vec![T::ZERO; numel(&in_shape)];
                for (oi, (&a, &gv)) in saved.iter().zip(g.data()).enumerate() {
                    dx[((oi / inner) * len + a) * inner + oi % inner] = gv;
                }
                vec![Some(Tensor::from_vec(dx, &in_shape))]
            }
        })?;
        Ok((v, arg))
    }
}

#[cfg(test)]
mod tests {
    use crate::check_op;
    use crate::gradcheck::uniform;
    use crate::{Tensor, Var};

    #[test]
    fn sums_and_means() {
        check_op!("sum", vec![uniform(&[3, 4], -1.0, 1.0, 1)], |v| Ok(v[0].sum())).unwrap();
        check_op!("mean", vec![uniform(&[3, 4], -1.0, 1.0, 2)], |v| Ok(v[0].mean())).unwrap();
        for axis in 0..3 {
            for keep in [false, true] {
                check_op!("sum_axis", vec![uniform(&[2, 3, 4], -1.0, 1.0, 3)], |v| v[0].sum_axis(axis, keep)).unwrap();
                check_op!("mean_axis", vec![uniform(&[2, 3, 4], -1.0, 1.0, 4)], |v| v[0].mean_axis(axis, keep))
                    .unwrap();
            }
        }
        // Large enough for the chunked parallel paths (column sums of a tall matrix, total sum).
        check_op!("sum_axis", vec![uniform(&[3000, 20], -1.0, 1.0, 5)], |v| v[0].sum_axis(0, false)).unwrap();
        check_op!("sum", vec![uniform(&[70000], -1.0, 1.0, 6)], |v| Ok(v[0].sum())).unwrap();
    }

    #[test]
    fn max_over_each_axis() {
        // Uniform random values have no ties, so the max is differentiable at the check points.
        for axis in 0..3 {
            check_op!("max_axis", vec![uniform(&[2, 3, 4], -1.0, 1.0, 7 + axis as u64)], |v| v[0]
                .max_axis(axis, false))
            .unwrap();
        }
    }

    #[test]
    fn max_ties_go_to_the_first_index() {
        let tape = crate::Tape::new();
        let x = tape.leaf(Tensor::new(vec![1.0f64, 3.0, 3.0, 2.0], &[1, 4]).unwrap());
        let (m, arg) = x.max_axis_with_argmax(1, false).unwrap();
        assert_eq!(arg, vec![1]);
        let g = tape.backward(&m.sum()).unwrap();
        assert_eq!(g.get(&x).unwrap().data(), &[0.0, 1.0, 0.0, 0.0]);
        let e = Var::constant(Tensor::<f32>::zeros(&[2, 0])).max_axis(1, false).unwrap_err();
        assert!(e.to_string().contains("empty"));
    }
}

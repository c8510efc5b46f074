//! Softmax and log-softmax over the last axis, shifted by the row maximum (the shift is a constant:
//! the result does not depend on it, so it needs no gradient and the exponentials never overflow).

use crate::element::Float;
use crate::error::{Error, Result};
use crate::parallel;
use crate::tensor::Tensor;
use crate::var::{record_with, Var};

fn last_axis<T: Float>(op: &str, x: &Var<T>) -> Result<usize> {
    match x.shape().last() {
        Some(&n) if n > 0 => Ok(n),
        _ => Err(Error::new(op, format!("needs a non-empty last axis, got shape {:?}", x.shape()))),
    }
}

/// Row-wise `x - max - log(sum(exp(x - max)))`.
pub(crate) fn log_softmax_rows<T: Float>(x: &[T], cols: usize) -> Vec<T> {
    let mut out = x.to_vec();
    parallel::for_each_row(&mut out, cols, |_, row| {
        let m = row.iter().fold(row[0], |m, &v| m.max(v));
        let s = row.iter().fold(T::ZERO, |s, &v| s + (v - m).exp());
        let lse = m + s.ln();
        row.iter_mut().for_each(|v| *v -= lse);
    });
    out
}

/// Row-wise softmax.
pub(crate) fn softmax_rows<T: Float>(x: &[T], cols: usize) -> Vec<T> {
    let mut out = x.to_vec();
    parallel::for_each_row(&mut out, cols, |_, row| {
        let m = row.iter().fold(row[0], |m, &v| m.max(v));
        let mut s = T::ZERO;
        for v in row.iter_mut() {
            *v = (*v - m).exp();
            s += *v;
        }
        let inv = T::ONE / s;
        row.iter_mut().for_each(|v| *v *= inv);
    });
    out
}

/// Records a row-wise op over the last axis (`cols` wide) whose backward needs only its output `y`:
/// `grad_row(dx, y_row)` turns each row of the upstream gradient, held in `dx`, into the input's.
fn record_rowwise<T: Float>(
    op: &'static str,
    x: &Var<T>,
    y: Tensor<T>,
    cols: usize,
    grad_row: fn(&mut [T], &[T]),
) -> Result<Var<T>> {
    record_with(op, &[x], y, |y| {
        let saved = y.clone();
        move |g, _| {
            let mut dx = g.data().to_vec();
            let yd = saved.data();
            parallel::for_each_row(&mut dx, cols, |r, row| grad_row(row, &yd[r * cols..(r + 1) * cols]));
            vec![Some(Tensor::from_vec(dx, saved.shape()))]
        }
    })
}

impl<T: Float> Var<T> {
    /// Softmax over the last axis. Backward: `dx = y * (g - sum(g * y))` per row.
    pub fn softmax(&self) -> Result<Var<T>> {
        let cols = last_axis("softmax", self)?;
        let y = Tensor::from_vec(softmax_rows(self.value().data(), cols), self.shape());
        record_rowwise("softmax", self, y, cols, |row, yr| {
            let dot = row.iter().zip(yr).fold(T::ZERO, |s, (&g, &y)| s + g * y);
            for (d, &y) in row.iter_mut().zip(yr) {
                *d = y * (*d - dot);
            }
        })
    }

    /// Log-softmax over the last axis. Backward: `dx = g - softmax(x) * sum(g)` per row.
    pub fn log_softmax(&self) -> Result<Var<T>> {
        let cols = last_axis("log_softmax", self)?;
        let y = Tensor::from_vec(log_softmax_rows(self.value().data(), cols), self.shape());
        record_rowwise("log_softmax", self, y, cols, |row, yr| {
            let s = row.iter().fold(T::ZERO, |s, &g| s + g);
            for (d, &y) in row.iter_mut().zip(yr) {
                *d -= y.exp() * s;
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::check_op;
    use crate::gradcheck::uniform;
    use crate::{Tensor, Var};

    #[test]
    fn softmax_and_log_softmax() {
        check_op!("softmax", vec![uniform(&[4, 6], -3.0, 3.0, 1)], |v| v[0].softmax()).unwrap();
        check_op!("log_softmax", vec![uniform(&[4, 6], -3.0, 3.0, 2)], |v| v[0].log_softmax()).unwrap();
        check_op!("softmax", vec![uniform(&[2, 3, 5], -3.0, 3.0, 3)], |v| v[0].softmax()).unwrap();
        check_op!("log_softmax", vec![uniform(&[7], -3.0, 3.0, 4)], |v| v[0].log_softmax()).unwrap();
    }

    #[test]
    fn stable_for_huge_logits() {
        let x = Var::constant(Tensor::new(vec![1000.0f32, 0.0, -1000.0], &[1, 3]).unwrap());
        let y = x.log_softmax().unwrap();
        assert!(y.value().all_finite());
        assert_eq!(y.value().data()[0], 0.0);
        assert_eq!(x.softmax().unwrap().value().data(), &[1.0, 0.0, 0.0]);
    }
}

//! Matrix product of 2-D tensors, either operand optionally transposed, through faer.
//!
//! With `C = op(A) op(B)`: `d op(A) = dC op(B)^T` and `d op(B) = op(A)^T dC`; each gradient is written
//! straight into the stored layout of its operand by choosing the GEMM's transpose flags, so no
//! transposed copy is ever made.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::linalg::{gemm, Gemm, Operand};
use crate::tensor::Tensor;
use crate::var::{record_with, Var};

/// (rows, cols) of `op(X)` for a 2-D `X`, or an error naming the operand.
fn dims2(op: &str, which: &str, shape: &[usize], t: bool) -> Result<(usize, usize)> {
    match shape {
        [r, c] => Ok(if t { (*c, *r) } else { (*r, *c) }),
        _ => Err(Error::new(op, format!("{which} must be 2-D, got shape {shape:?}"))),
    }
}

/// `op(a) op(b)` of plain tensors (no tape).
pub(crate) fn matmul_tensors<T: Float>(a: &Tensor<T>, ta: bool, b: &Tensor<T>, tb: bool) -> Result<Tensor<T>> {
    let (m, k) = dims2("matmul", "lhs", a.shape(), ta)?;
    let (k2, n) = dims2("matmul", "rhs", b.shape(), tb)?;
    if k != k2 {
        let show = |s: &[usize], t: bool| format!("{s:?}{}", if t { "^T" } else { "" });
        return Err(Error::new(
            "matmul",
            format!("inner dimensions differ: {} x {}", show(a.shape(), ta), show(b.shape(), tb)),
        ));
    }
    let mut c = vec![T::ZERO; m * n];
    gemm(Gemm::new([m, n, k], Operand::new(a.data(), ta), Operand::new(b.data(), tb)), &mut c);
    Ok(Tensor::from_vec(c, &[m, n]))
}

impl<T: Float> Var<T> {
    /// `self @ other` for 2-D tensors `[m, k] x [k, n]`.
    pub fn matmul(&self, other: &Var<T>) -> Result<Var<T>> {
        self.matmul_t(false, other, false)
    }

    /// `op(self) @ op(other)` where `op` transposes when its flag is set (e.g. `x @ w^T`).
    pub fn matmul_t(&self, ta: bool, other: &Var<T>, tb: bool) -> Result<Var<T>> {
        let y = matmul_tensors(self.value(), ta, other.value(), tb)?;
        let (m, k) = dims2("matmul", "lhs", self.shape(), ta)?;
        let n = y.shape()[1];
        record_with("matmul", &[self, other], y, |_| {
            let (a_shape, b_shape) = (self.shape().to_vec(), other.shape().to_vec());
            // Save each operand only if the *other* one needs a gradient.
            let a = other.requires_grad().then(|| self.value().clone());
            let b = self.requires_grad().then(|| other.value().clone());
            move |g, needs| {
                let gd = g.data();
                let ga = needs[0].then(|| {
                    let b = b.as_ref().unwrap().data();
                    let mut da = vec![T::ZERO; m * k];
                    if ta {
                        gemm(Gemm::new([k, m, n], Operand::new(b, tb), Operand::transposed(gd)), &mut da);
                    } else {
                        gemm(Gemm::new([m, k, n], Operand::plain(gd), Operand::new(b, !tb)), &mut da);
                    }
                    Tensor::from_vec(da, &a_shape)
                });
                let gb = needs[1].then(|| {
                    let a = a.as_ref().unwrap().data();
                    let mut db = vec![T::ZERO; k * n];
                    if tb {
                        gemm(Gemm::new([n, k, m], Operand::transposed(gd), Operand::new(a, ta)), &mut db);
                    } else {
                        gemm(Gemm::new([k, n, m], Operand::new(a, !ta), Operand::plain(gd)), &mut db);
                    }
                    Tensor::from_vec(db, &b_shape)
                });
                vec![ga, gb]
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
    fn every_transpose_combination() {
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            let sa = if ta { [4, 3] } else { [3, 4] };
            let sb = if tb { [5, 4] } else { [4, 5] };
            check_op!("matmul", vec![uniform(&sa, -1.0, 1.0, 1), uniform(&sb, -1.0, 1.0, 2)], |v| v[0]
                .matmul_t(ta, &v[1], tb))
            .unwrap();
        }
    }

    #[test]
    fn large_enough_for_the_parallel_gemm() {
        check_op!("matmul", vec![uniform(&[200, 120], -1.0, 1.0, 3), uniform(&[120, 90], -1.0, 1.0, 4)], |v| v[0]
            .matmul(&v[1]))
        .unwrap();
    }

    #[test]
    fn shape_errors_show_both_operands() {
        let a = Var::constant(Tensor::<f64>::zeros(&[3, 4]));
        let b = Var::constant(Tensor::<f64>::zeros(&[5, 2]));
        let e = a.matmul(&b).unwrap_err().to_string();
        assert!(e.contains("matmul") && e.contains("[3, 4]") && e.contains("[5, 2]"), "{e}");
        let e = a.matmul(&Var::constant(Tensor::zeros(&[4]))).unwrap_err().to_string();
        assert!(e.contains("2-D"), "{e}");
    }
}

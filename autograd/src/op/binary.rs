//! Binary arithmetic with broadcasting: add, sub, mul, div. Gradients go through [`sum_to_shape`].

use super::broadcast::{broadcast_shape, sum_to_shape, zip_broadcast};
use crate::element::Float;
use crate::error::{Error, Result};
use crate::tensor::Tensor;
use crate::var::{record_with, Var};

#[derive(Clone, Copy, Debug)]
enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

impl BinOp {
    fn name(self) -> &'static str {
        match self {
            BinOp::Add => "add",
            BinOp::Sub => "sub",
            BinOp::Mul => "mul",
            BinOp::Div => "div",
        }
    }
}

fn binary<T: Float>(op: BinOp, a: &Var<T>, b: &Var<T>) -> Result<Var<T>> {
    let shape = broadcast_shape(a.shape(), b.shape()).ok_or_else(|| Error::shapes(op.name(), a.shape(), b.shape()))?;
    let (av, bv) = (a.value(), b.value());
    let y = match op {
        BinOp::Add => zip_broadcast(av, bv, &shape, |x, y| x + y),
        BinOp::Sub => zip_broadcast(av, bv, &shape, |x, y| x - y),
        BinOp::Mul => zip_broadcast(av, bv, &shape, |x, y| x * y),
        BinOp::Div => zip_broadcast(av, bv, &shape, |x, y| x / y),
    };
    record_with(op.name(), &[a, b], y, |y| {
        let (sa, sb) = (a.shape().to_vec(), b.shape().to_vec());
        // Save only what the derivative reads: add/sub nothing, mul the other operand, div both.
        let (keep_a, keep_b) = match op {
            BinOp::Add | BinOp::Sub => (None, None),
            BinOp::Mul => (b.requires_grad().then(|| av.clone()), a.requires_grad().then(|| bv.clone())),
            BinOp::Div => (None, Some(bv.clone())),
        };
        let keep_y = matches!(op, BinOp::Div).then(|| y.clone());
        move |g: &Tensor<T>, needs| {
            let out = g.shape().to_vec();
            let ga = needs[0].then(|| {
                let full = match op {
                    BinOp::Add | BinOp::Sub => g.clone(),
                    BinOp::Mul => zip_broadcast(g, keep_b.as_ref().unwrap(), &out, |g, b| g * b),
                    BinOp::Div => zip_broadcast(g, keep_b.as_ref().unwrap(), &out, |g, b| g / b),
                };
                sum_to_shape(&full, &sa)
            });
            let gb = needs[1].then(|| {
                let full = match op {
                    BinOp::Add => g.clone(),
                    BinOp::Sub => g.map(|v| -v),
                    BinOp::Mul => zip_broadcast(g, keep_a.as_ref().unwrap(), &out, |g, a| g * a),
                    // d(a/b)/db = -y / b.
                    BinOp::Div => {
                        let gy = g.zip_map(keep_y.as_ref().unwrap(), |g, y| g * y);
                        zip_broadcast(&gy, keep_b.as_ref().unwrap(), &out, |gy, b| -gy / b)
                    }
                };
                sum_to_shape(&full, &sb)
            });
            vec![ga, gb]
        }
    })
}

impl<T: Float> Var<T> {
    /// a + b, broadcasting.
    pub fn add(&self, other: &Var<T>) -> Result<Var<T>> {
        binary(BinOp::Add, self, other)
    }

    /// a - b, broadcasting.
    pub fn sub(&self, other: &Var<T>) -> Result<Var<T>> {
        binary(BinOp::Sub, self, other)
    }

    /// a · b elementwise, broadcasting.
    pub fn mul(&self, other: &Var<T>) -> Result<Var<T>> {
        binary(BinOp::Mul, self, other)
    }

    /// a / b elementwise, broadcasting.
    pub fn div(&self, other: &Var<T>) -> Result<Var<T>> {
        binary(BinOp::Div, self, other)
    }
}

#[cfg(test)]
mod tests {
    use crate::check_op;
    use crate::gradcheck::{positive, uniform};

    #[test]
    fn same_shape() {
        let ins = || vec![uniform(&[3, 4], -1.0, 1.0, 1), positive(&[3, 4], 0.5, 2.0, 2)];
        check_op!("add", ins(), |v| v[0].add(&v[1])).unwrap();
        check_op!("sub", ins(), |v| v[0].sub(&v[1])).unwrap();
        check_op!("mul", ins(), |v| v[0].mul(&v[1])).unwrap();
        check_op!("div", ins(), |v| v[0].div(&v[1])).unwrap();
    }

    #[test]
    fn row_column_scalar_and_two_sided_broadcast() {
        for (sa, sb) in [
            (vec![4, 3], vec![3]),
            (vec![4, 3], vec![4, 1]),
            (vec![4, 3], vec![]),
            (vec![4, 1], vec![1, 3]),
            (vec![2, 3, 2], vec![3, 1]),
        ] {
            let ins = || vec![uniform(&sa, -1.0, 1.0, 3), positive(&sb, 0.5, 2.0, 4)];
            check_op!("add", ins(), |v| v[0].add(&v[1])).unwrap();
            check_op!("sub", ins(), |v| v[1].sub(&v[0])).unwrap();
            check_op!("mul", ins(), |v| v[0].mul(&v[1])).unwrap();
            check_op!("div", ins(), |v| v[0].div(&v[1])).unwrap();
        }
    }

    #[test]
    fn large_broadcast_uses_parallel_kernels_identically() {
        let ins = vec![uniform(&[300, 200], -1.0, 1.0, 5), positive(&[200], 0.5, 2.0, 6)];
        check_op!("mul", ins, |v| v[0].mul(&v[1])).unwrap();
    }

    #[test]
    fn same_input_twice_accumulates() {
        // d/dx (x * x) = 2x: the node is used twice and the two gradients must add up.
        check_op!("mul", vec![uniform(&[5], -1.0, 1.0, 7)], |v| v[0].mul(&v[0])).unwrap();
    }

    #[test]
    fn incompatible_shapes_name_the_op_and_both_shapes() {
        let a = crate::Var::constant(crate::Tensor::<f32>::zeros(&[3, 4]));
        let b = crate::Var::constant(crate::Tensor::<f32>::zeros(&[3]));
        let e = a.add(&b).unwrap_err().to_string();
        assert!(e.contains("add") && e.contains("[3, 4]") && e.contains("[3]"), "{e}");
    }
}

//! `leaky_relu(a + b)` as one op: the residual junction of KPConv's bottleneck block. The backward reads
//! the output's sign only, so the sum before the activation is never stored.

use autograd::{leaky, leaky_grad, record_with, Error, Float, Result, Var};

/// `y = a + b` where positive, `slope (a + b)` elsewhere; `a` and `b` have one shape (no broadcasting).
pub(crate) fn add_leaky_relu<T: Float>(a: &Var<T>, b: &Var<T>, slope: f64) -> Result<Var<T>> {
    if a.shape() != b.shape() {
        return Err(Error::shapes("add_leaky_relu", a.shape(), b.shape()));
    }
    let s = T::from_f64(slope);
    let y = a.value().zip_map(b.value(), |x, z| leaky(x + z, s));
    record_with("add_leaky_relu", &[a, b], y, |y| {
        let ys = y.clone();
        move |g, needs| {
            let dz = g.zip_map(&ys, |g, y| leaky_grad(g, y, s));
            vec![needs[0].then(|| dz.clone()), needs[1].then_some(dz)]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::{away_from_zero, uniform};
    use autograd::Tensor;

    #[test]
    fn gradients_and_value() {
        // a + b kept away from the kink: b is small, a away from zero.
        let inputs = vec![away_from_zero(&[20, 6], 2.0, 0.2, 1), uniform(&[20, 6], -0.1, 0.1, 2)];
        check_op!("add_leaky_relu", inputs, |v| add_leaky_relu(&v[0], &v[1], 0.1)).unwrap();
        let (a, b) = (Var::constant(uniform(&[5, 3], -1.0, 1.0, 3)), Var::constant(uniform(&[5, 3], -1.0, 1.0, 4)));
        let fused = add_leaky_relu(&a, &b, 0.1).unwrap();
        assert_eq!(fused.value(), a.add(&b).unwrap().leaky_relu(0.1).value());
        assert!(add_leaky_relu(&a, &Var::constant(Tensor::zeros(&[3, 5])), 0.1).is_err());
    }
}

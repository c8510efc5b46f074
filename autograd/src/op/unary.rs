//! Elementwise unary ops: exp, log, sqrt, square, abs, neg, relu, leaky_relu, sigmoid, clamp and the
//! scalar ops. Each backward saves either the input or the output, whichever its derivative needs.

use crate::element::Float;
use crate::tensor::Tensor;
use crate::var::{record_with, Var};

/// What a unary backward reads: the op's input `x` or its output `y`.
#[derive(Clone, Copy)]
enum Saved {
    Input,
    Output,
    Nothing,
}

/// `y = f(x)` with `dx = d(saved, g)` elementwise.
fn unary<T, F, D>(op: &'static str, x: &Var<T>, f: F, saved: Saved, d: D) -> Var<T>
where
    T: Float,
    F: Fn(T) -> T + Sync,
    D: Fn(T, T) -> T + Sync + 'static,
{
    let y = x.value().map(f);
    record_with(op, &[x], y, |y| {
        let keep = match saved {
            Saved::Input => Some(x.value().clone()),
            Saved::Output => Some(y.clone()),
            Saved::Nothing => None,
        };
        move |g: &Tensor<T>, _| {
            let dx = match &keep {
                Some(s) => s.zip_map(g, &d),
                None => g.map(|gv| d(T::ZERO, gv)),
            };
            vec![Some(dx)]
        }
    })
    .expect("unary op: a single input cannot disagree with itself")
}

impl<T: Float> Var<T> {
    /// e^x.
    pub fn exp(&self) -> Var<T> {
        unary("exp", self, |v| v.exp(), Saved::Output, |y, g| g * y)
    }

    /// Natural logarithm (inputs must be positive).
    pub fn log(&self) -> Var<T> {
        unary("log", self, |v| v.ln(), Saved::Input, |x, g| g / x)
    }

    /// Square root (inputs must be non-negative; the gradient at 0 is infinite).
    pub fn sqrt(&self) -> Var<T> {
        unary("sqrt", self, |v| v.sqrt(), Saved::Output, |y, g| g / (y + y))
    }

    /// x².
    pub fn square(&self) -> Var<T> {
        unary("square", self, |v| v * v, Saved::Input, |x, g| g * (x + x))
    }

    /// |x|; the gradient at exactly 0 is taken as 0.
    pub fn abs(&self) -> Var<T> {
        unary(
            "abs",
            self,
            |v| v.abs(),
            Saved::Input,
            |x, g| {
                if x > T::ZERO {
                    g
                } else if x < T::ZERO {
                    -g
                } else {
                    T::ZERO
                }
            },
        )
    }

    /// -x.
    pub fn neg(&self) -> Var<T> {
        unary("neg", self, |v| -v, Saved::Nothing, |_, g| -g)
    }

    /// max(x, 0); the gradient at exactly 0 is taken as 0.
    pub fn relu(&self) -> Var<T> {
        unary("relu", self, |v| v.max(T::ZERO), Saved::Output, |y, g| if y > T::ZERO { g } else { T::ZERO })
    }

    /// x for x > 0, slope·x otherwise (KPConv uses slope 0.1).
    pub fn leaky_relu(&self, slope: f64) -> Var<T> {
        let s = T::from_f64(slope);
        unary(
            "leaky_relu",
            self,
            move |v| super::leaky::leaky(v, s),
            Saved::Input,
            move |x, g| super::leaky::leaky_grad(g, x, s),
        )
    }

    /// 1 / (1 + e^-x), computed without overflow for large |x|.
    pub fn sigmoid(&self) -> Var<T> {
        let f = |v: T| {
            if v >= T::ZERO {
                T::ONE / (T::ONE + (-v).exp())
            } else {
                let e = v.exp();
                e / (T::ONE + e)
            }
        };
        unary("sigmoid", self, f, Saved::Output, |y, g| g * y * (T::ONE - y))
    }

    /// x limited to [lo, hi]; the gradient is 1 strictly inside and 0 at or beyond the bounds.
    pub fn clamp(&self, lo: f64, hi: f64) -> Var<T> {
        let (l, h) = (T::from_f64(lo), T::from_f64(hi));
        unary(
            "clamp",
            self,
            move |v| v.max(l).min(h),
            Saved::Input,
            move |x, g| {
                if x > l && x < h {
                    g
                } else {
                    T::ZERO
                }
            },
        )
    }

    /// x + c.
    pub fn add_scalar(&self, c: f64) -> Var<T> {
        let c = T::from_f64(c);
        unary("add_scalar", self, move |v| v + c, Saved::Nothing, |_, g| g)
    }

    /// x · c.
    pub fn mul_scalar(&self, c: f64) -> Var<T> {
        let c = T::from_f64(c);
        unary("mul_scalar", self, move |v| v * c, Saved::Nothing, move |_, g| g * c)
    }

    /// c - x.
    pub fn rsub_scalar(&self, c: f64) -> Var<T> {
        let c = T::from_f64(c);
        unary("rsub_scalar", self, move |v| c - v, Saved::Nothing, |_, g| -g)
    }

    /// c / x (inputs must be non-zero).
    pub fn rdiv_scalar(&self, c: f64) -> Var<T> {
        let c = T::from_f64(c);
        unary("rdiv_scalar", self, move |v| c / v, Saved::Input, move |x, g| -g * c / (x * x))
    }

    /// x^p for a constant exponent p (inputs must be positive unless p is an integer).
    pub fn powf(&self, p: f64) -> Var<T> {
        unary(
            "powf",
            self,
            move |v| T::from_f64(v.to_f64().powf(p)),
            Saved::Input,
            move |x, g| g * T::from_f64(p * x.to_f64().powf(p - 1.0)),
        )
    }
}

#[cfg(test)]
mod tests {
    use crate::check_op;
    use crate::gradcheck::{away_from_zero, positive, uniform};

    #[test]
    fn exp_log_sqrt_square() {
        check_op!("exp", vec![uniform(&[3, 4], -2.0, 2.0, 1)], |v| Ok(v[0].exp())).unwrap();
        check_op!("log", vec![positive(&[3, 4], 0.2, 3.0, 2)], |v| Ok(v[0].log())).unwrap();
        check_op!("sqrt", vec![positive(&[5], 0.2, 3.0, 3)], |v| Ok(v[0].sqrt())).unwrap();
        check_op!("square", vec![uniform(&[2, 3], -2.0, 2.0, 4)], |v| Ok(v[0].square())).unwrap();
    }

    #[test]
    fn kinked_ops_away_from_their_kinks() {
        check_op!("abs", vec![away_from_zero(&[4, 5], 2.0, 0.1, 5)], |v| Ok(v[0].abs())).unwrap();
        check_op!("relu", vec![away_from_zero(&[4, 5], 2.0, 0.1, 6)], |v| Ok(v[0].relu())).unwrap();
        check_op!("leaky_relu", vec![away_from_zero(&[4, 5], 2.0, 0.1, 7)], |v| Ok(v[0].leaky_relu(0.1))).unwrap();
        // clamp's kinks sit at the bounds: inputs avoid ±0.5 by drawing from |x| in [0.6, 2] or [0, 0.4].
        let mut x = uniform(&[30], -0.4, 0.4, 8);
        for (i, v) in x.data_mut().iter_mut().enumerate() {
            if i % 3 == 0 {
                *v = v.signum() * (0.6 + v.abs() * 3.0);
            }
        }
        check_op!("clamp", vec![x], |v| Ok(v[0].clamp(-0.5, 0.5))).unwrap();
    }

    #[test]
    fn neg_sigmoid_and_scalars() {
        check_op!("neg", vec![uniform(&[7], -1.0, 1.0, 9)], |v| Ok(v[0].neg())).unwrap();
        check_op!("sigmoid", vec![uniform(&[3, 3], -6.0, 6.0, 10)], |v| Ok(v[0].sigmoid())).unwrap();
        check_op!("add_scalar", vec![uniform(&[3], -1.0, 1.0, 11)], |v| Ok(v[0].add_scalar(2.5))).unwrap();
        check_op!("mul_scalar", vec![uniform(&[3], -1.0, 1.0, 12)], |v| Ok(v[0].mul_scalar(-1.5))).unwrap();
        check_op!("rsub_scalar", vec![uniform(&[3], -1.0, 1.0, 13)], |v| Ok(v[0].rsub_scalar(1.0))).unwrap();
        check_op!("rdiv_scalar", vec![positive(&[4], 0.5, 2.0, 14)], |v| Ok(v[0].rdiv_scalar(2.0))).unwrap();
        check_op!("powf", vec![positive(&[4], 0.5, 2.0, 15)], |v| Ok(v[0].powf(-0.5))).unwrap();
    }

    #[test]
    fn sigmoid_is_stable_for_large_inputs() {
        let x = crate::Var::constant(crate::Tensor::new(vec![-1000.0f32, 1000.0], &[2]).unwrap());
        assert_eq!(x.sigmoid().value().data(), &[0.0, 1.0]);
    }
}

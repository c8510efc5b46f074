//! The leaky ReLU's value and gradient, the one definition every op with a fused activation uses (batch
//! norm, the residual add, `Var::leaky_relu`). Both arms are computed and one is selected, rather than
//! branched to: a loop over them compiles to vector compares and blends, and each element's arithmetic is
//! the same as the branch's.

use crate::Float;

/// `v` where positive, `slope * v` elsewhere.
#[inline(always)]
pub fn leaky<T: Float>(v: T, slope: T) -> T {
    let leaked = slope * v;
    if v > T::ZERO {
        v
    } else {
        leaked
    }
}

/// The gradient `g` through a leaky ReLU whose input (or output: same sign, as `slope > 0`) is `at`.
#[inline(always)]
pub fn leaky_grad<T: Float>(g: T, at: T, slope: T) -> T {
    let leaked = slope * g;
    if at > T::ZERO {
        g
    } else {
        leaked
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_and_gradient_on_both_sides_of_the_kink() {
        assert_eq!(leaky(2.0f32, 0.1), 2.0);
        assert_eq!(leaky(-2.0f32, 0.1), -0.2);
        assert_eq!(leaky(0.0f64, 0.1), 0.0);
        assert_eq!(leaky_grad(3.0f32, 1.0, 0.1), 3.0);
        assert_eq!(leaky_grad(3.0f64, -1.0, 0.1), 0.30000000000000004);
        assert_eq!(leaky_grad(3.0f32, 0.0, 0.1), 3.0f32 * 0.1);
    }
}

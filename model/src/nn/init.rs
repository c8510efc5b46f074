//! Parameter initialisers, seeded and platform independent (as in PyTorch's defaults).

use autograd::{Float, Tensor};
use rand::Rng;

/// Uniform in `[-1/sqrt(fan_in), 1/sqrt(fan_in))`: PyTorch's `kaiming_uniform_(a = sqrt(5))`, the
/// default of `nn.Linear` weights and biases and of KPConv's weights (with fan_in = Cin * Cout there).
pub(crate) fn kaiming_uniform<T: Float>(shape: &[usize], fan_in: usize, rng: &mut impl Rng) -> Tensor<T> {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    Tensor::rand_uniform(shape, -bound, bound, rng)
}

//! Optimisers with PyTorch's conventions: SGD with momentum and L2 weight decay (KPConv's optimiser) and
//! Adam; gradient values clipped elementwise first (KPConv clips values to ±100, not the norm).

use crate::error::{Result, TrainError};
mod adam;
mod sgd;

pub(crate) use adam::Adam;
pub(crate) use sgd::Sgd;

use autograd::Tensor;

/// One optimiser over a fixed list of parameters; the per-parameter state follows the list's order.
pub trait Optimizer {
    /// Applies one update with learning rate `lr` to `params` given their `grads` (same order and shapes).
    fn step(&mut self, lr: f64, params: &mut [Tensor<f32>], grads: &[Tensor<f32>]) -> Result<()>;
    /// The state tensors to checkpoint, with a suffix each (e.g. `momentum`), per parameter.
    fn state(&self) -> Vec<(String, Vec<Tensor<f32>>)>;
    /// Restores the state saved by [`Optimizer::state`].
    fn load_state(&mut self, state: Vec<(String, Vec<Tensor<f32>>)>) -> Result<()>;
}

/// Clips every gradient value to `[-limit, limit]` in place; returns how many values were clipped.
pub fn clip_grad_values(grads: &mut [Tensor<f32>], limit: f32) -> usize {
    let mut clipped = 0;
    for g in grads.iter_mut() {
        if g.data().iter().any(|v| v.abs() > limit) {
            for v in g.data_mut() {
                if v.abs() > limit {
                    *v = v.clamp(-limit, limit);
                    clipped += 1;
                }
            }
        }
    }
    clipped
}

/// Checks that `params` and `grads` pair up (count and shapes), naming the first mismatch.
pub(crate) fn check_pairs(params: &[Tensor<f32>], grads: &[Tensor<f32>], state_len: usize) -> Result<()> {
    if params.len() != grads.len() || params.len() != state_len {
        return Err(TrainError::invalid(
            "optimiser",
            format!("{} parameters, {} gradients, state for {} parameters", params.len(), grads.len(), state_len),
        ));
    }
    for (i, (p, g)) in params.iter().zip(grads).enumerate() {
        if p.shape() != g.shape() {
            return Err(TrainError::invalid(
                "optimiser",
                format!("parameter {i} has shape {:?} but its gradient {:?}", p.shape(), g.shape()),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_limits_values_only() {
        let mut g = vec![Tensor::new(vec![150.0, -3.0, -200.0], &[3]).unwrap()];
        assert_eq!(clip_grad_values(&mut g, 100.0), 2);
        assert_eq!(g[0].data(), &[100.0, -3.0, -100.0]);
    }
}

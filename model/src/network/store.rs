//! What every network of this crate shares: one [`ParamStore`] holding its parameters and buffers. The
//! accessors a trainer needs (the store, the parameter count, the batch-norm updates of a training pass)
//! are defined once here over [`Network::params`] and [`Network::params_mut`].

use crate::nn::context::{apply_updates, BufferUpdates};
use crate::params::ParamStore;
use autograd::{Float, Result};

/// Name prefixes of the instance branch's tensors (its decoder and head), in PanosterK and PanosterS.
pub(crate) const INSTANCE_DECODER: &str = "inst_decoder";
/// See [`INSTANCE_DECODER`].
pub(crate) const INSTANCE_HEAD: &str = "inst_head";

/// True for a tensor of the instance branch (`inst_decoder.*`, `inst_head.*`): what
/// `optim.instance_lr_scale` applies to.
pub fn in_instance_branch(name: &str) -> bool {
    let first = name.split('.').next().unwrap_or(name);
    first == INSTANCE_DECODER || first == INSTANCE_HEAD
}

/// Name prefix of the encoder's tensors, in PanosterK and PanosterS.
pub(crate) const ENCODER: &str = "encoder";

/// True for a tensor of the encoder (`encoder.*`): what `optim.encoder_lr_scale` applies to.
pub fn in_encoder(name: &str) -> bool {
    name.split('.').next() == Some(ENCODER)
}

/// `Network` for a network type `$net<T>` whose [`ParamStore`] is its field `store`.
macro_rules! network_over_store {
    ($net:ident) => {
        impl<T: autograd::Float> $crate::network::Network<T> for $net<T> {
            fn params(&self) -> &$crate::params::ParamStore<T> {
                &self.store
            }

            fn params_mut(&mut self) -> &mut $crate::params::ParamStore<T> {
                &mut self.store
            }
        }
    };
}
pub(crate) use network_over_store;

/// A network whose parameters and buffers live in one [`ParamStore`] (PanosterK, PanosterS).
pub trait Network<T: Float> {
    /// The parameters and buffers.
    fn params(&self) -> &ParamStore<T>;

    /// The parameters and buffers, for the optimiser and for loading a checkpoint.
    fn params_mut(&mut self) -> &mut ParamStore<T>;

    /// Number of trainable scalars.
    fn num_parameters(&self) -> usize {
        self.params().num_trainable()
    }

    /// Applies the running-statistics updates of a training forward pass.
    fn apply_buffer_updates(&mut self, updates: BufferUpdates<T>) -> Result<()> {
        apply_updates(self.params_mut(), updates)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_instance_branch_is_its_decoder_and_head_only() {
        assert!(in_instance_branch("inst_decoder.0.unary.weight"));
        assert!(in_instance_branch("inst_head.mlp.bias"));
        assert!(!in_instance_branch("sem_head.mlp.bias"));
        assert!(!in_instance_branch("encoder.0.kpconv.weight"));
        assert!(!in_instance_branch("inst_headless.weight"));
    }

    #[test]
    fn the_encoder_is_its_own_prefix_only() {
        assert!(in_encoder("encoder.0.kpconv.weights") && in_encoder("encoder.res1.conv1.weight"));
        assert!(!in_encoder("encoders.0.weight") && !in_encoder("inst_decoder.0.unary.weight"));
    }
}

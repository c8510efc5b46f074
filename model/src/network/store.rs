//! What every network of this crate shares: one [`ParamStore`] holding its parameters and buffers. The
//! accessors a trainer needs (the store, the parameter count, the batch-norm updates of a training pass)
//! are defined once here over [`Network::params`] and [`Network::params_mut`].

use crate::nn::context::{apply_updates, BufferUpdates};
use crate::params::ParamStore;
use autograd::{Float, Result};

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

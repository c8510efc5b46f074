//! What a forward pass carries besides its inputs: the bound parameter values, the mode (batch norm
//! uses batch statistics in training and running statistics in evaluation), and the running-statistics
//! updates produced on the way, which the caller applies to the store after the step.

use crate::params::{Bound, ParamId, ParamStore};
use autograd::{Float, Result, Tensor, Var};
use std::cell::RefCell;

/// New values of buffers (batch-norm running statistics) produced by a forward pass, in order.
pub type BufferUpdates<T> = Vec<(ParamId, Tensor<T>)>;

/// Training (batch statistics, running statistics updated) or evaluation (running statistics used).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Batch norm normalises with the statistics of the current points and updates its running ones.
    Train,
    /// Batch norm normalises with its running statistics.
    Eval,
}

/// The state of one forward pass.
pub struct Context<'a, T: Float> {
    params: &'a Bound<T>,
    mode: Mode,
    // Modules take `&self` in forward; the updates are collected here and applied by the caller.
    updates: RefCell<BufferUpdates<T>>,
}

impl<'a, T: Float> Context<'a, T> {
    /// A context over bound parameter values.
    pub(crate) fn new(params: &'a Bound<T>, mode: Mode) -> Self {
        Context { params, mode, updates: RefCell::new(Vec::new()) }
    }

    /// The value of a parameter or buffer.
    pub(crate) fn param(&self, id: ParamId) -> &Var<T> {
        self.params.get(id)
    }

    /// The mode.
    pub(crate) fn mode(&self) -> Mode {
        self.mode
    }

    /// Records a new value for a buffer (applied after the pass).
    pub(crate) fn update_buffer(&self, id: ParamId, value: Tensor<T>) {
        self.updates.borrow_mut().push((id, value));
    }

    /// The buffer updates of the pass, in the order they were made.
    pub(crate) fn into_updates(self) -> BufferUpdates<T> {
        self.updates.into_inner()
    }
}

/// Writes buffer updates (from [`Context::into_updates`]) into the store.
pub(crate) fn apply_updates<T: Float>(store: &mut ParamStore<T>, updates: BufferUpdates<T>) -> Result<()> {
    for (id, t) in updates {
        store.set(id, t)?;
    }
    Ok(())
}

//! Layers shared by the blocks: batch norm over all points (with a fused leaky ReLU), linear layers, the
//! fused residual junction, initialisers, and the forward [`Context`] (bound parameters, train/eval mode,
//! running-statistics updates).

pub(crate) mod add_leaky;
pub mod batch_norm;
pub mod context;
pub(crate) mod init;
pub(crate) mod linear;

pub(crate) use add_leaky::add_leaky_relu;
pub(crate) use batch_norm::BatchNorm;
pub use context::{Context, Mode};
pub(crate) use linear::Linear;

/// Negative slope of every leaky ReLU in KPConv's networks.
pub(crate) const LEAKY_SLOPE: f64 = 0.1;

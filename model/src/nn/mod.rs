//! Layers shared by the blocks: batch norm over all points (with a fused leaky ReLU), linear layers, the
//! fused residual junction, initialisers, and the forward [`Context`] (bound parameters, train/eval mode,
//! running-statistics updates).

pub mod add_leaky;
pub mod batch_norm;
pub mod context;
pub mod init;
pub mod linear;

pub use add_leaky::add_leaky_relu;
pub use batch_norm::BatchNorm;
pub use context::{Context, Mode};
pub use linear::Linear;

/// Negative slope of every leaky ReLU in KPConv's networks.
pub const LEAKY_SLOPE: f64 = 0.1;

//! Layers shared by the blocks: batch norm over all points, linear layers, initialisers, and the
//! forward [`Context`] (bound parameters, train/eval mode, running-statistics updates).

pub mod batch_norm;
pub mod context;
pub mod init;
pub mod linear;

pub use batch_norm::BatchNorm;
pub use context::{Context, Mode};
pub use linear::Linear;

/// Negative slope of every leaky ReLU in KPConv's networks.
pub const LEAKY_SLOPE: f64 = 0.1;

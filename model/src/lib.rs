//! model: PanosterK (the two-branch KPConv network), its building blocks, and the Panoster losses.
//!
//! - [`loss`]: weighted cross-entropy, Lovász-softmax, the soft confusion matrix, impurity and
//!   fragmentation, their weighted total, and the class weights.
//! - [`nn`]: batch norm over all points, linear layers, the forward context that carries the mode and
//!   the running-statistics updates.
//! - [`params`]: the parameter store (stable names, trainable tensors and buffers).
//! - [`npy`]: a minimal `.npy` reader for the cross-check fixtures.

pub mod config;
pub mod det_sum;
pub mod loss;
pub mod nn;
pub mod npy;
pub mod params;

pub use params::{Bound, ParamId, ParamStore, Role};

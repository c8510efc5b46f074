//! model: the two Panoster networks, PanosterK (the two-branch KPConv network on points) and PanosterS
//! (SalsaNext on a range image), their building blocks, and the Panoster losses both train with.
//!
//! - [`network`]: [`PanosterK`] (`new(&PanosterConfig, seed)`, `forward(tape, &Pyramid, features, mode)`)
//!   and the panoptic fusion; [`config`]: the architecture, its sizes and block plan (KPConv's by default).
//! - [`blocks`]: KPConv's `simple`, `resnetb(_strided)`, `unary` blocks and the geometric tape ops.
//! - [`salsanext`]: [`PanosterS`] (`new(&SalsaNextConfig, seed)`, `forward(tape, image [H, W, C], mode,
//!   dropout_seed)`) with its [`SalsaNextConfig`], SalsaNext's blocks and the seeded Dropout2d sites.
//! - [`loss`]: weighted cross-entropy, Lovász-softmax, the soft confusion matrix, impurity and
//!   fragmentation, their weighted total, and the class weights.
//! - [`nn`]: batch norm over all points, linear layers, the forward context that carries the mode and
//!   the running-statistics updates.
//! - [`params`]: the parameter store (stable names, trainable tensors and buffers).

mod blocks;
pub mod config;
pub mod loss;
pub mod network;
pub mod nn;
mod params;
mod salsanext;

pub use blocks::Geometry;
pub use config::{Arch, InstanceCoordinates, ModelConfig, PanosterConfig};
pub use network::{panoptic_fusion, Network, Outputs, Panoptic, PanosterK};
pub use nn::Mode;
pub use params::{Bound, Param, ParamId, ParamStore, Role};
pub use salsanext::{PanosterS, SalsaNextConfig};

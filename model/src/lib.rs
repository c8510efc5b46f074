//! model: the two Panoster networks, PanosterK (the two-branch KPConv network on points) and PanosterS
//! (SalsaNext on a range image), their building blocks, and the Panoster losses both train with.
//!
//! Public surface (what `train`, `bench` and the binary use):
//! - [`PanosterK`] (`new(&PanosterConfig, seed)`, `forward(tape, &Geometry, features, mode)`) over a
//!   [`Geometry`] (a sample's pyramid, ready for the tape ops), and [`panoptic_fusion`]; [`network`] also
//!   names the parameter groups (`in_encoder`, `in_instance_branch`).
//! - [`PanosterS`] (`new(&SalsaNextConfig, seed)`, `forward(tape, image [H, W, C], mode, dropout_seed)`) with
//!   its [`SalsaNextConfig`] (SalsaNext's sizes; `paper()` is the paper's).
//! - [`config`]: [`ModelConfig`] holds one of the two ([`Arch`]); [`PanosterConfig`]: KPConv's sizes and plan.
//! - [`loss`]: weighted cross-entropy, Lovász-softmax, the soft confusion matrix, impurity and
//!   fragmentation, their weighted total ([`loss::panoster_loss`]), and the class weights.
//! - [`Network`] over a [`ParamStore`] (stable names, trainable tensors and buffers) bound to a tape as
//!   [`Bound`]; [`nn`]: the forward [`Mode`] and context, and batch norm's momentum.
//!
//! Inside: KPConv's blocks (`blocks/`), SalsaNext's blocks and seeded Dropout2d sites (`salsanext/`), batch
//! norm over all points and the linear layers (`nn/`).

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

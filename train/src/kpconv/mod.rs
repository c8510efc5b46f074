//! PanosterK's training side. Per scan ([`prepare`]): points within `crop_radius` of the sensor,
//! grid-subsampled at `first_dl` (barycentres; the full 32-bit label by majority vote, so an instance keeps
//! one class), at most `max_points` (a seeded random subset if more). Then (`sample`): features `[1, z]`
//! or `[1, z, remission]` (z the sensor-frame height, not augmented), training ids and per-scan instance
//! ids, the augmentation of the coordinates the network sees (`augment`), and the point pyramid with the
//! calibrated neighbour limits ([`stats`]). [`network`] is its side of [`crate::network::TrainNetwork`];
//! `predict` carries layer-0 predictions to every raw point.

pub(crate) mod augment;
pub(crate) mod memory;
pub mod network;
pub(crate) mod predict;
pub mod prepare;
pub(crate) mod sample;
pub mod stats;

pub use sample::{build_sample, eval_sample, train_sample, Sample};

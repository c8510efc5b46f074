//! The training input pipeline: SemanticKITTI-layout scans (real or synthetic) turned into network inputs.
//!
//! Per scan ([`prepare`]): points within `crop_radius` of the sensor, grid-subsampled at `first_dl`
//! (barycentres; the full 32-bit label by majority vote, so an instance keeps one class), at most
//! `max_points` (a seeded random subset if more). Then ([`sample`]): features `[1, z]` (z the sensor-frame
//! height, not augmented; remission optional), training ids and per-scan instance ids, the augmentation of
//! the coordinates the network sees ([`augment`]), and the point pyramid with the calibrated neighbour limits
//! ([`stats`], cached in the run folder). [`loader`] prepares the next samples in a background thread; what
//! it yields for a step depends only on the seed and the step, so a resumed run sees the same data.

pub mod augment;
pub mod loader;
pub mod prepare;
pub mod range_image;
pub mod sample;
pub mod source;
pub mod stats;

pub use augment::augment_points;
pub use loader::{scan_for_step, step_seed, Loader};
pub use prepare::{subsample_scan, Prepared};
pub use sample::{build_sample, Sample};
pub use source::{labeled_scans, read_raw, RawScan};
pub use stats::DatasetStats;

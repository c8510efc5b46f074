//! eval: the official SemanticKITTI panoptic metric (PQ, SQ, RQ, PQ-dagger, mIoU) and the paper's
//! post-processing, on labels read with the `kitti` crate. Knows no autograd.
//!
//! Public surface (what `train`, `bench`, the binary and the fuzz targets use):
//! - [`panoptic`]: [`panoptic::PanopticEval`] (`new(min_points)`, `add_scan`, `merge`, `summary`) and its
//!   [`panoptic::Scores`]; over files, [`panoptic::pair_files`], [`panoptic::evaluate_pairs`] and
//!   [`panoptic::evaluate_dataset`].
//! - [`post`]: [`post::apply`] with a [`post::PostConfig`] (splitter, merger, cyclists) and its [`post::PostStats`].
//! - [`EvalError`] and [`Result`].

mod error;
pub mod panoptic;
pub mod post;

pub use error::{EvalError, Result};

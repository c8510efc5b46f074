//! eval: SemanticKITTI I/O and label tables, the official panoptic metric and the post-processing. Knows no autograd.

pub mod error;
pub mod kitti;
pub mod panoptic;
pub mod post;

pub use error::{EvalError, Result};

//! eval: the official SemanticKITTI panoptic metric (PQ, SQ, RQ, PQ-dagger, mIoU) and the paper's
//! post-processing, on labels read with the `kitti` crate. Knows no autograd.

mod error;
pub mod panoptic;
pub mod post;

pub use error::{EvalError, Result};

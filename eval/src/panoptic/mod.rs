//! The official SemanticKITTI panoptic metric (PQ, SQ, RQ, PQ-dagger, mIoU) and the dataset driver.
//!
//! See `../shared/design/semantickitti.md` sections 3-5: this module copies the official scorer,
//! quirks included (whole 32-bit label as the segment id, gt-ignored points dropped from both sides,
//! IoU > 0.5 for things and stuff alike, unmatched segments counted from `min_points`, means over all
//! 19 classes).

mod accumulator;
mod dataset;
mod numpy_sum;
mod scores;

pub use accumulator::*;
pub use dataset::*;
pub use scores::*;

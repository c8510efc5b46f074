//! PanosterK: a shared KPConv encoder, two decoders with the same skips (semantic, instance), the two
//! heads, and the panoptic fusion of their outputs.

pub(crate) mod decoder;
pub(crate) mod disposition;
pub(crate) mod encoder;
pub(crate) mod fusion;
pub(crate) mod head;
pub(crate) mod panoster;
pub(crate) mod predict;
pub(crate) mod store;

pub use fusion::{panoptic_fusion, Panoptic};
pub use panoster::{Outputs, PanosterK};
pub use store::{in_encoder, in_instance_branch, Network};
pub(crate) use store::{INSTANCE_DECODER, INSTANCE_HEAD};

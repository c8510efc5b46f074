//! PanosterK: a shared KPConv encoder, two decoders with the same skips (semantic, instance), the two
//! heads, and the panoptic fusion of their outputs.

pub mod decoder;
pub mod encoder;
pub mod fusion;
pub mod head;
pub mod panoster;
pub mod store;

pub use fusion::{panoptic_fusion, Panoptic};
pub use panoster::{Outputs, PanosterK};
pub use store::{in_encoder, in_instance_branch, Network, ENCODER, INSTANCE_DECODER, INSTANCE_HEAD};

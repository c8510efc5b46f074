//! PanosterS's training pipeline: range-image samples ([`sample`]), its side of the training loop
//! ([`network`]: loss over the valid pixels, predictions carried back to every raw point by [`predict`]),
//! and its dataset statistics ([`stats`]).

pub mod network;
pub mod predict;
pub mod sample;
pub mod stats;

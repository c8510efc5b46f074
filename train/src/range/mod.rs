//! PanosterS's training side: the spherical projection onto a range image and SalsaNext's augmentation
//! ([`projection`]), range-image samples ([`sample`]), its side of the training loop (`network`: loss
//! over the valid pixels), predictions carried back to every raw point ([`predict`]) by RangeNet++'s kNN
//! vote (`knn`), and its dataset statistics (`stats`).

pub(crate) mod knn;
pub(crate) mod memory;
pub(crate) mod network;
pub mod predict;
pub mod projection;
pub mod sample;
pub(crate) mod stats;

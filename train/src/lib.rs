//! train: the data pipeline, the built-in LiDAR simulator, rendering, training and inference.

pub mod render;
pub mod synth;

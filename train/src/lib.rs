//! train: the data pipeline, the built-in LiDAR simulator, rendering, training, inference and checkpoints.

pub mod checkpoint;
pub mod optim;
pub mod render;
pub mod synth;

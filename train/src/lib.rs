//! train: the data loader, the LiDAR simulator, training, inference and checkpoints.

pub mod checkpoint;
pub mod optim;

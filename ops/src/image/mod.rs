//! Differentiable ops on channels-last images `[H, W, C]` (one range image, batch 1) for SalsaNext:
//! convolution, average pooling, pixel shuffle and channel dropout. Batch norm over the pixels is the
//! model's `BatchNorm` on the `[H W, C]` view, leaky ReLU and channel concat are autograd's own ops.

pub mod avg_pool2d;
pub mod conv2d;
pub mod dropout2d;
pub mod pixel_shuffle;

pub use avg_pool2d::{avg_pool2d, PoolSpec};
pub use conv2d::{conv2d, Conv2dSpec};
pub use dropout2d::dropout2d;
pub use pixel_shuffle::pixel_shuffle;

//! Point-cloud ops for KPConv: grid subsampling, radius neighbours, the multi-scale pyramid, kernel point
//! dispositions, and the KPConv, max-pool and nearest-upsample kernels (forward and backward).
//!
//! Public surface (what `model`, `train` and `bench` use): the geometry outside the tape (f32 points):
//! [`grid_subsample()`], [`radius_neighbors`] (kiddo 6, nearest first, shadow-padded [`NeighborList`]s carrying
//! their `autograd::InverseIndex`), [`nearest_points`], [`calibrate_neighbor_limits`], [`Pyramid::build`]
//! with its [`PyramidConfig`] (its lists from a cell grid, the k-d tree's lists bit for bit),
//! [`kernel_disposition`] and [`conv_kernel_points`]; and the tape ops below.
//!
//! Differentiable ops on the `autograd` tape (generic over f32/f64), each with its gradient check beside it:
//!
//! | op | gradients | checks |
//! |---|---|---|
//! | [`kpconv()`] | features, weights | dense reference and adjoint identities; f64 gradcheck (full and fast); f32 vs f64; 1 vs 2/3 threads; PyTorch fixtures (`tests/kpconv_fixture.rs`) |
//! | [`max_pool()`] | features | gradcheck (full and fast) with shadow slots; f32 vs f64; threads |
//! | [`nearest_upsample()`] | features | gradcheck (full and fast) with shadow entries; f32 vs f64; threads |
//!
//! | [`image::conv2d()`], [`image::avg_pool2d()`], [`image::pixel_shuffle()`], [`image::dropout2d()`] | input (and weights, bias) | direct reference; gradcheck (full and fast); f32 vs f64; threads |
//!
//! `tests/pyramid_ops.rs` checks them together on a pyramid, end to end. KPConv's slice-level kernels
//! ([`kpconv_forward`], [`kpconv_grad_features`], [`kpconv_grad_weights`] over a [`KpConvGeometry`]) are
//! public too, for the PyTorch fixtures and the benchmarks; max-pool's and upsample's stay inside.

mod calibration;
mod cell_grid;
mod error;
mod grid_subsample;
pub mod image;
mod kernel_points;
pub mod kpconv;
mod max_pool;
mod nearest_upsample;
mod neighbors;
pub mod pyramid;

pub use calibration::calibrate_neighbor_limits;
pub use error::{OpsError, Result};
pub use grid_subsample::{grid_subsample, grid_subsample_points, Subsampled};
pub use kernel_points::{conv_kernel_points, kernel_disposition, DispositionConfig};
pub use kpconv::{
    kpconv, kpconv_forward, kpconv_grad_features, kpconv_grad_weights, KpConvGeometry, SharedKpConvGeometry,
};
pub use max_pool::max_pool;
pub use nearest_upsample::{nearest_upsample, nearest_upsample_rows};
pub use neighbors::{nearest_points, radius_neighbors, NeighborList};
pub use pyramid::{layer_points, Pyramid, PyramidConfig};

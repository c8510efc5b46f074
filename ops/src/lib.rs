//! Point-cloud ops for KPConv: grid subsampling, radius neighbours, the multi-scale pyramid, kernel point
//! dispositions, and the KPConv, max-pool and nearest-upsample kernels (forward and backward).

pub mod bench_inputs;
pub mod calibration;
pub mod error;
pub mod grid_subsample;
pub mod inverse_index;
pub mod kernel_points;
pub mod kpconv;
pub mod max_pool;
pub mod nearest_upsample;
pub mod neighbors;
pub mod pyramid;
mod tasks;

pub use calibration::calibrate_neighbor_limits;
pub use error::{OpsError, Result};
pub use grid_subsample::{grid_subsample, grid_subsample_points, Subsampled};
pub use inverse_index::InverseIndex;
pub use kernel_points::{conv_kernel_points, kernel_disposition, DispositionConfig};
pub use kpconv::{kpconv, kpconv_forward, kpconv_grad_features, kpconv_grad_weights, KpConvGeometry};
pub use max_pool::{max_pool, max_pool_backward, max_pool_forward};
pub use nearest_upsample::{nearest_upsample, nearest_upsample_backward, nearest_upsample_forward};
pub use neighbors::{radius_neighbors, NeighborList, SupportTree};
pub use pyramid::{layer_points, Pyramid, PyramidConfig};

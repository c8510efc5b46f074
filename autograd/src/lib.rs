//! autograd: dense f32/f64 tensors, a reverse-mode tape, faer matmuls and gradient checks.
//!
//! Public surface (what `ops`, `model`, `train`, `bench` and the binary use):
//! - [`Tensor`]: a row-major tensor with a runtime shape and shared storage.
//! - [`Tape`], [`Var`]: values recorded for reverse mode; [`Tape::backward`] returns [`Gradients`].
//! - Ops are methods on [`Var`] (`add`, `matmul`, `log_softmax`, `gather_rows`, ...) plus [`concat`] and
//!   [`where_mask`]; a custom op is one call to [`record`] (see `CUSTOM_OPS.md`).
//! - [`no_grad`] turns recording off (inference); [`Var::detach`] stops the gradient of one value.
//! - [`gradcheck`] holds the finite-difference checks every op's tests use.
//! - [`linalg`]: the one GEMM ([`linalg::gemm`] of a [`linalg::Gemm`]) and the CPU kernel level;
//!   [`parallel`]: the fixed-order row and chunk helpers other crates' kernels run on; [`device`]: CPU or
//!   cuBLAS; [`buffer_pool`] and [`op_profile`]: the tensor pool and the per-op times `panoster bench` reports.
//!
//! `exp`, `sqrt`, `square`, `abs`, `sigmoid`, `add_scalar`, `rsub_scalar`, `rdiv_scalar`, `powf`, `mean_axis`,
//! `split` and [`where_mask`] have no caller outside this crate: they stay public with the rest of the tape's
//! op set, each gradient-checked, so that a network or a loss needs no new op for them.

pub mod buffer_pool;
#[cfg(feature = "cuda")]
mod cuda;
pub mod device;
mod element;
mod error;
mod grad_mode;
pub mod gradcheck;
mod inverse_index;
pub mod linalg;
mod op;
pub mod op_profile;
pub mod parallel;
mod tape;
mod tensor;
mod var;

pub use device::{Device, DeviceError};
pub use element::Float;
pub use error::{Error, Result};
pub use grad_mode::{no_grad, NoGradGuard};
pub use inverse_index::InverseIndex;
pub use op::leaky::{leaky, leaky_grad};
pub use op::select::where_mask;
pub use op::shape::concat;
pub use tape::{Gradients, Tape};
pub use tensor::Tensor;
pub use var::{is_recording, record, record_with, Var};

//! autograd: dense f32/f64 tensors, a reverse-mode tape, faer matmuls and gradient checks.

pub mod element;
pub mod linalg;

pub use element::Float;

//! The built-in differentiable ops. Each file holds an op family's forward, backward and gradient checks;
//! most are methods on [`crate::Var`].

pub mod binary;
pub mod broadcast;
pub mod gather;
pub mod matmul;
pub mod reduce;
pub mod select;
pub mod shape;
pub mod softmax;
pub mod unary;

//! The built-in differentiable ops. Each file holds an op family's forward, backward and gradient checks;
//! most are methods on [`crate::Var`].

pub(crate) mod binary;
pub(crate) mod broadcast;
pub(crate) mod gather;
pub(crate) mod leaky;
pub(crate) mod matmul;
pub(crate) mod reduce;
pub(crate) mod select;
pub(crate) mod shape;
pub(crate) mod softmax;
pub(crate) mod unary;

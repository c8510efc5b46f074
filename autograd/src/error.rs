//! The error type of every fallible op: it names the op and what was wrong (shapes, indices).

use std::fmt;

/// An op refused its inputs; the message names the op and the offending shapes or values.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Error {
    /// The op (or tensor) that failed, e.g. `"matmul"`.
    pub op: String,
    /// What is wrong.
    pub msg: String,
}

impl Error {
    /// An error of `op` with a free-form message.
    pub fn new(op: impl Into<String>, msg: impl Into<String>) -> Self {
        Error { op: op.into(), msg: msg.into() }
    }

    /// Two shapes that `op` cannot combine.
    pub fn shapes(op: &str, a: &[usize], b: &[usize]) -> Self {
        Error::new(op, format!("incompatible shapes {a:?} and {b:?}"))
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.op, self.msg)
    }
}

impl std::error::Error for Error {}

impl From<Error> for String {
    fn from(e: Error) -> String {
        e.to_string()
    }
}

/// `Result` with the autograd [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

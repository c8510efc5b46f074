//! The error type of the autograd crate: an op that refused its inputs (naming the op and the offending
//! shapes or values), or a failure inside a named caller (a layer, a file) with its cause kept.

use std::sync::Arc;

/// A shared, thread-safe cause kept inside an [`Error`].
pub(crate) type Cause = Arc<dyn std::error::Error + Send + Sync + 'static>;

/// An autograd (or tape-op) error.
#[derive(Clone, Debug, thiserror::Error)]
pub enum Error {
    /// An op refused its inputs; the message names the offending shapes or values.
    #[error("{op}: {msg}")]
    Op {
        /// The op (or tensor) that failed, e.g. `"matmul"`.
        op: String,
        /// What is wrong.
        msg: String,
    },
    /// A failure inside `context` (e.g. a layer `kpconv enc.0.conv`), with the error that caused it.
    #[error("{context}: {source}")]
    Within {
        /// Who failed: the layer, file or step.
        context: String,
        /// The cause.
        #[source]
        source: Cause,
    },
    /// The GEMM device could not be chosen, or a GPU call failed (the library or call is named).
    #[error(transparent)]
    Device(#[from] crate::device::DeviceError),
    /// A check of `gradcheck` failed: the op checked and what differs.
    #[error("{op}: {what}")]
    Check {
        /// The op (the name given to the check).
        op: String,
        /// What differs (the element, the analytic and numeric values).
        what: String,
    },
    /// An error of another crate's op (e.g. a point-cloud op) passed through the tape unchanged.
    #[error(transparent)]
    Foreign(Cause),
}

impl Error {
    /// An error of `op` with a free-form message.
    pub fn new(op: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Op { op: op.into(), msg: msg.into() }
    }

    /// Two shapes that `op` cannot combine.
    pub fn shapes(op: &str, a: &[usize], b: &[usize]) -> Self {
        Error::new(op, format!("incompatible shapes {a:?} and {b:?}"))
    }

    /// `source` as the cause of a failure of `context`.
    pub fn within(context: impl Into<String>, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        Error::Within { context: context.into(), source: Arc::new(source) }
    }

    /// Another crate's error, carried unchanged (same message, kept as the variant's payload).
    pub fn foreign(source: impl std::error::Error + Send + Sync + 'static) -> Self {
        Error::Foreign(Arc::new(source))
    }

    /// The error with `who` added to the op name (`"batch_norm (enc.0.bn)"`); an error that is not an
    /// op's own becomes the cause of a failure of `who`.
    pub fn qualified(self, who: &str) -> Self {
        match self {
            Error::Op { op, msg } => Error::Op { op: format!("{op} ({who})"), msg },
            other => Error::within(who, other),
        }
    }
}

/// `Result` with the autograd [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn messages_name_the_op_and_keep_the_cause() {
        let e = Error::new("matmul", "incompatible shapes [2, 3] and [4, 5]");
        assert_eq!(e.to_string(), "matmul: incompatible shapes [2, 3] and [4, 5]");
        assert!(e.source().is_none());
        let w = Error::within("kpconv enc.0", e.clone());
        assert_eq!(w.to_string(), "kpconv enc.0: matmul: incompatible shapes [2, 3] and [4, 5]");
        assert_eq!(w.source().map(|s| s.to_string()), Some(e.to_string()));
        assert_eq!(e.clone().qualified("bn").to_string(), "matmul (bn): incompatible shapes [2, 3] and [4, 5]");
        let io = std::io::Error::other("disk on fire");
        let f = Error::foreign(io);
        assert_eq!(f.to_string(), "disk on fire");
        assert!(matches!(&f, Error::Foreign(c) if c.downcast_ref::<std::io::Error>().is_some()));
    }
}

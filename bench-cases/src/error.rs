//! The error type of the benchmark inputs: which file or case, and the cause.

use std::path::PathBuf;

/// What went wrong while building a benchmark input.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A point-cloud op failed while building a case.
    #[error(transparent)]
    Ops(#[from] ops::OpsError),
    /// An autograd op failed while running a case.
    #[error(transparent)]
    Autograd(#[from] autograd::Error),
    /// A scan file could not be read.
    #[error(transparent)]
    Scan(#[from] kitti::FileError),
    /// An `.npz` archive could not be read.
    #[error("{path}: {source}", path = path.display())]
    Npz {
        /// The archive.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: std::io::Error,
    },
    /// An `.npz` archive lacks an array or holds one of the wrong kind.
    #[error("{path}: array {array}: {what}", path = path.display())]
    NpzArray {
        /// The archive.
        path: PathBuf,
        /// The array's name.
        array: String,
        /// What is wrong.
        what: String,
    },
    /// A case cannot be built from the given input.
    #[error("bench case {case}: {what}")]
    Case {
        /// The case.
        case: &'static str,
        /// What is wrong.
        what: String,
    },
}

/// `Result` with [`BenchError`].
pub type Result<T> = std::result::Result<T, BenchError>;

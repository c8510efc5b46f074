//! The error type of the benchmarks: which entry, case or file, and the cause.

use std::path::PathBuf;

/// What went wrong while building or running a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A scan file could not be read.
    #[error(transparent)]
    Scan(#[from] kitti::FileError),
    /// A SemanticKITTI value without meaning (a split, a training id).
    #[error(transparent)]
    Kitti(#[from] kitti::KittiError),
    /// A training step, a sample or a preset failed.
    #[error(transparent)]
    Train(#[from] train::TrainError),
    /// A point-cloud op failed while building or running a case.
    #[error(transparent)]
    Ops(#[from] ops::OpsError),
    /// An autograd op failed while running a case.
    #[error(transparent)]
    Autograd(#[from] autograd::Error),
    /// A training step failed (a non-finite loss keeps its kind).
    #[error(transparent)]
    Step(#[from] train::error::StepError),
    /// Scoring failed.
    #[error(transparent)]
    Eval(#[from] eval::EvalError),
    /// A benchmark's files could not be written.
    #[error(transparent)]
    Io(#[from] kitti::IoError),
    /// The results could not be written as JSON to the file (`--json`).
    #[error("{}: cannot write the results as JSON: {source}", path.display())]
    Results {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// An entry name or a setting the harness refuses; the message names it.
    #[error("{0}")]
    Usage(String),
    /// A failure inside an entry, with its cause.
    #[error("{context}: {source}")]
    Within {
        /// Who failed (`bench matmul`).
        context: String,
        /// The cause.
        #[source]
        source: Box<BenchError>,
    },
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

impl BenchError {
    /// An I/O failure on `path` while doing `what`.
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        BenchError::Io(kitti::IoError::new(path, what, source))
    }

    /// This error (or another crate's) as the cause of a failure of `context`.
    pub(crate) fn within(context: impl Into<String>, source: impl Into<BenchError>) -> Self {
        BenchError::Within { context: context.into(), source: Box::new(source.into()) }
    }
}

/// `Result` with [`BenchError`].
pub type Result<T, E = BenchError> = std::result::Result<T, E>;

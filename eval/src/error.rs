//! The error type of the eval crate: which file, scan or step failed and why, with the cause kept.

use kitti::FileError;
use std::path::PathBuf;

/// An error from an `eval` function.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A scan, label or prediction file could not be read or written, or is malformed.
    #[error(transparent)]
    File(#[from] FileError),
    /// A SemanticKITTI value without meaning (a split name, a training id above 19).
    #[error(transparent)]
    Kitti(#[from] kitti::KittiError),
    /// The dataset layout is not what the benchmark expects (a missing folder, a file without its
    /// counterpart, files of one scan whose point counts differ); names the file or folder.
    #[error("{}: {what}", path.display())]
    Dataset {
        /// The file or folder concerned.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// One scan pair failed to score: both files and the cause.
    #[error("{} vs {}: {source}", gt.display(), pred.display())]
    Pair {
        /// The ground-truth labels.
        gt: PathBuf,
        /// The predictions.
        pred: PathBuf,
        /// Why it failed.
        #[source]
        source: Box<EvalError>,
    },
    /// A function rejected its input (mismatched lengths, an id out of range, a non-finite coordinate).
    #[error("{op}: {message}")]
    Invalid {
        /// The step that rejected it (e.g. `post-processing`, `dbscan`, `prediction`).
        op: &'static str,
        /// What is wrong, with the values involved.
        message: String,
    },
}

impl EvalError {
    /// An [`EvalError::Invalid`] of `op`.
    pub(crate) fn invalid(op: &'static str, message: impl Into<String>) -> Self {
        EvalError::Invalid { op, message: message.into() }
    }

    /// An [`EvalError::Dataset`] naming `path`.
    pub(crate) fn dataset(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        EvalError::Dataset { path: path.into(), what: what.into() }
    }
}

/// `Result` with [`EvalError`].
pub type Result<T> = std::result::Result<T, EvalError>;

//! The error type of the kitti crate: a file that cannot be read or written, or a value that has no
//! SemanticKITTI meaning (a split name, a training id).

use crate::files::FileError;
use std::path::PathBuf;

/// A file or folder that could not be read, written, created or removed: the path, what was being done and
/// the system's error (the one I/O error of the crates that write files: kitti, sim, train, bench).
#[derive(Debug, thiserror::Error)]
#[error("{}: {what}: {source}", path.display())]
pub struct IoError {
    /// The file or folder.
    pub(crate) path: PathBuf,
    /// What was being done (`cannot read`).
    pub(crate) what: &'static str,
    /// The cause.
    #[source]
    pub(crate) source: std::io::Error,
}

impl IoError {
    /// The failure of `what` on `path`.
    pub fn new(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        IoError { path: path.into(), what, source }
    }
}

/// Why a kitti function failed.
#[derive(Debug, thiserror::Error)]
pub enum KittiError {
    /// A scan, label or prediction file could not be read or written, or is malformed.
    #[error(transparent)]
    File(#[from] FileError),
    /// A value the dataset has no meaning for (a split name, a training id above 19).
    #[error("{op}: {message}")]
    Invalid {
        /// What rejected it (`split`, `prediction`).
        op: &'static str,
        /// What is wrong, with the values involved.
        message: String,
    },
}

impl KittiError {
    /// A [`KittiError::Invalid`] of `op`.
    pub(crate) fn invalid(op: &'static str, message: impl Into<String>) -> Self {
        KittiError::Invalid { op, message: message.into() }
    }
}

//! The error type of the kitti crate: a file that cannot be read or written, or a value that has no
//! SemanticKITTI meaning (a split name, a training id).

use crate::files::FileError;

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
    pub fn invalid(op: &'static str, message: impl Into<String>) -> Self {
        KittiError::Invalid { op, message: message.into() }
    }
}

//! The error type of the renderer: a picture that cannot be drawn from what it was given, or not written.

use std::path::PathBuf;

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The file could not be written.
    #[error(transparent)]
    File(#[from] kitti::FileError),
    /// The inputs do not make a picture (counts that differ, an extent or size out of range).
    #[error("{op}: {what}")]
    Invalid {
        /// What rejected them (`render_bev`, `write_ply`, `colouring`).
        op: &'static str,
        /// What is wrong, with the values involved.
        what: String,
    },
    /// The image could not be encoded as PNG.
    #[error("{}: png {what}: {source}", path.display())]
    Png {
        /// The file being written.
        path: PathBuf,
        /// The part being written (`header`, `data`, `end`).
        what: &'static str,
        /// The encoder's error.
        #[source]
        source: png::EncodingError,
    },
}

impl RenderError {
    /// `op` rejected its inputs.
    pub fn invalid(op: &'static str, what: impl Into<String>) -> Self {
        RenderError::Invalid { op, what: what.into() }
    }
}

/// `Result` with [`RenderError`].
pub type Result<T> = std::result::Result<T, RenderError>;

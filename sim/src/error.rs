//! The error type of the simulator: a configuration it cannot simulate, or a dataset file it cannot read or
//! write, naming the file.

use std::path::PathBuf;

/// Why the simulator failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A SemanticKITTI scan or label file could not be read or written.
    #[error(transparent)]
    File(#[from] kitti::FileError),
    /// A folder or file could not be read, written or removed.
    #[error(transparent)]
    Io(#[from] kitti::IoError),
    /// A folder or file that is not what the simulator expects (scans it did not make, no scans at all).
    #[error("{}: {what}", path.display())]
    Dataset {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong with it.
        what: String,
    },
    /// The manifest could not be written.
    #[error("{what}: {source}")]
    Json {
        /// What was being written.
        what: String,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A configuration that cannot be simulated (a sequence out of range, an unusable sensor).
    #[error("{op}: {what}")]
    Invalid {
        /// What rejected it (`synth`, `SensorConfig`).
        op: String,
        /// What is wrong, with the values involved.
        what: String,
    },
}

impl SimError {
    /// An I/O failure on `path` while doing `what`.
    pub(crate) fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        SimError::Io(kitti::IoError::new(path, what, source))
    }

    /// A folder or file that is not what the simulator expects.
    pub(crate) fn file(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        SimError::Dataset { path: path.into(), what: what.into() }
    }

    /// A JSON failure of `what`.
    pub(crate) fn json(what: impl Into<String>, source: serde_json::Error) -> Self {
        SimError::Json { what: what.into(), source }
    }

    /// `op` rejected its configuration.
    pub(crate) fn invalid(op: impl Into<String>, what: impl Into<String>) -> Self {
        SimError::Invalid { op: op.into(), what: what.into() }
    }
}

/// `Result` with [`SimError`].
pub type Result<T, E = SimError> = std::result::Result<T, E>;

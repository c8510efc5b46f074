//! The error type of the train crate: what failed (a file, a config key, a scan, a step, an option) with
//! the cause kept as the source, so that the binary can print the whole chain on one line.

use crate::distributed::SyncError;
use std::path::PathBuf;
use std::sync::Arc;

/// Why a training, inference or data-pipeline function failed; the message names the file, key or scan.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A tape op, layer or loss refused its inputs (autograd and model errors name the op and shapes).
    #[error(transparent)]
    Autograd(#[from] autograd::Error),
    /// A point-cloud op (subsampling, neighbours, the pyramid) refused its input.
    #[error(transparent)]
    Ops(#[from] ops::OpsError),
    /// The panoptic metric or the post-processing failed.
    #[error(transparent)]
    Eval(#[from] eval::EvalError),
    /// A SemanticKITTI value without meaning (a split name, a training id) or file.
    #[error(transparent)]
    Kitti(#[from] kitti::KittiError),
    /// The simulator could not make the built-in dataset.
    #[error(transparent)]
    Sim(#[from] sim::SimError),
    /// A SemanticKITTI scan, label or prediction file could not be read or written.
    #[error(transparent)]
    KittiFile(#[from] kitti::FileError),
    /// A file or folder could not be read, written or created.
    #[error(transparent)]
    Io(#[from] kitti::IoError),
    /// A TOML file (a config) could not be parsed.
    #[error("{}: not a valid config: {source}", path.display())]
    Toml {
        /// The file the text came from.
        path: PathBuf,
        /// The parser's error (line and column); boxed, it is large.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A config could not be turned into TOML.
    #[error("config: cannot write TOML: {0}")]
    TomlWrite(#[source] Box<toml::ser::Error>),
    /// A JSON file or message (run file, statistics, a rank's report) could not be parsed or written.
    #[error("{what}: {source}")]
    Json {
        /// The file or message and what was being done (`run.json: not a valid run file`).
        what: String,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A checkpoint could not be serialised or parsed as safetensors.
    #[error("{}: {what}: {source}", path.display())]
    Safetensors {
        /// The checkpoint.
        path: PathBuf,
        /// What was being done (`bad header`, `tensor 'w'`).
        what: String,
        /// The cause (boxed, it is large).
        #[source]
        source: Box<safetensors::SafeTensorError>,
    },
    /// A file whose content is not what it should be (a checkpoint without a tensor, a bad metadata value).
    #[error("{}: {what}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        what: String,
    },
    /// A config value out of range; the message starts with the key.
    #[error("{key} {problem}")]
    Config {
        /// The key (`optim.momentum`), or the keys that go together.
        key: String,
        /// What is wrong (`= 1 must be in [0, 1)`).
        problem: String,
    },
    /// A function or structure rejected its input (mismatched lengths, an id out of range).
    #[error("{op}: {what}")]
    Invalid {
        /// The function, structure or scan (`knn_labels`, `loader`).
        op: String,
        /// What is wrong, with the values involved.
        what: String,
    },
    /// Command-line options that do not go together (`--resume` without `--out`).
    #[error("{0}")]
    Usage(String),
    /// A failure inside `context` (a scan, a step, a file), with the error that caused it.
    #[error("{context}: {source}")]
    Within {
        /// Who failed.
        context: String,
        /// The cause.
        #[source]
        source: Box<TrainError>,
    },
    /// A loss term or gradient went NaN or infinite: the run stopped (the checkpoint on disk is intact).
    #[error("{0}")]
    NonFinite(String),
    /// A run that would not fit in this machine's memory (the estimate and the memory available).
    #[error("{0}")]
    Memory(String),
    /// The exchange between ranks failed.
    #[error(transparent)]
    Sync(#[from] SyncError),
    /// Failures that other ranks reported, as their messages came over the wire (`rank 1: ...`).
    #[error("{0}")]
    Ranks(String),
    /// A text value (a metadata entry, an environment variable) that does not parse as a number.
    #[error("{what}: {source}")]
    Parse {
        /// The value and where it came from (`run/last.safetensors: bad step metadata "x"`).
        what: String,
        /// The parser's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Bytes that should have been UTF-8 text (a path sent by rank 0).
    #[error("{what}: {source}")]
    Utf8 {
        /// What the text is.
        what: &'static str,
        /// The cause.
        #[source]
        source: std::string::FromUtf8Error,
    },
    /// A thread could not be started.
    #[error("cannot start {what}: {source}")]
    Spawn {
        /// The thread's job.
        what: &'static str,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The Ctrl-C handler could not be installed.
    #[error("cannot install the Ctrl-C handler: {0}")]
    Interrupt(#[source] Arc<ctrlc::Error>),
}

/// Why a training step failed: the one failure the loop answers differently (a non-finite loss or
/// gradient stops the run with advice), or any other error. Shared by the one-scan step, the batch and
/// the exchange between ranks, so it lives here rather than in one of them.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    /// A loss term or a gradient is NaN or infinite: the run must stop (the message names the step, the
    /// scan and the term or parameter).
    #[error("{0}")]
    NonFinite(String),
    /// Anything else (shapes, bad targets, a failed exchange), with its cause.
    #[error(transparent)]
    Other(#[from] TrainError),
}

impl TrainError {
    /// An I/O failure on `path` while doing `what`.
    pub fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        TrainError::Io(kitti::IoError::new(path, what, source))
    }

    /// The config text of `path` did not parse (or did not fit the config's types).
    pub(crate) fn toml(path: impl Into<PathBuf>, source: toml::de::Error) -> Self {
        TrainError::Toml { path: path.into(), source: Box::new(source) }
    }

    /// A safetensors failure on `path` while doing `what`.
    pub(crate) fn safetensors(
        path: impl Into<PathBuf>,
        what: impl Into<String>,
        source: safetensors::SafeTensorError,
    ) -> Self {
        TrainError::Safetensors { path: path.into(), what: what.into(), source: Box::new(source) }
    }

    /// A JSON failure of `what` (the file or message and what was being done).
    pub fn json(what: impl Into<String>, source: serde_json::Error) -> Self {
        TrainError::Json { what: what.into(), source }
    }

    /// `what` that did not parse, with the parser's error.
    pub(crate) fn parse(what: impl Into<String>, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        TrainError::Parse { what: what.into(), source: Box::new(source) }
    }

    /// A file whose content is wrong.
    pub(crate) fn file(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        TrainError::File { path: path.into(), what: what.into() }
    }

    /// A config value out of range.
    pub(crate) fn config(key: impl Into<String>, problem: impl Into<String>) -> Self {
        TrainError::Config { key: key.into(), problem: problem.into() }
    }

    /// `op` rejected its input.
    pub fn invalid(op: impl Into<String>, what: impl Into<String>) -> Self {
        TrainError::Invalid { op: op.into(), what: what.into() }
    }

    /// This error as the cause of a failure of `context`.
    pub(crate) fn within(self, context: impl Into<String>) -> Self {
        TrainError::Within { context: context.into(), source: Box::new(self) }
    }
}

impl From<toml::ser::Error> for TrainError {
    fn from(e: toml::ser::Error) -> Self {
        TrainError::TomlWrite(Box::new(e))
    }
}

/// Adds who failed to an error on its way up (`scan 00/000004`, a file name), keeping it as the cause.
pub trait Context<T> {
    /// The error, if any, as the cause of a failure of `context`.
    fn context(self, context: impl Into<String>) -> Result<T>;
    /// Like [`Context::context`], the context built only on failure.
    fn with_context<C: Into<String>>(self, context: impl FnOnce() -> C) -> Result<T>;
}

impl<T, E: Into<TrainError>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl Into<String>) -> Result<T> {
        self.map_err(|e| e.into().within(context))
    }

    fn with_context<C: Into<String>>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| e.into().within(context()))
    }
}

/// `Result` with [`TrainError`] (another error type can be named as the second parameter).
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn context_keeps_the_cause_and_names_who_failed() {
        let op = autograd::Error::new("matmul", "incompatible shapes [2, 3] and [4, 5]");
        let e = Err::<(), _>(op).context("scan 00/000004").unwrap_err();
        assert_eq!(e.to_string(), "scan 00/000004: matmul: incompatible shapes [2, 3] and [4, 5]");
        assert!(e.source().is_some_and(|c| c.to_string().starts_with("matmul")));
        assert!(matches!(&e, TrainError::Within { source, .. } if matches!(**source, TrainError::Autograd(_))));
        let io = TrainError::io("/x/run.json", "cannot read", std::io::Error::other("disk on fire"));
        assert_eq!(io.to_string(), "/x/run.json: cannot read: disk on fire");
        assert!(io.source().is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()));
        // Small enough to return by value everywhere (clippy's result_large_err draws the line at 128).
        assert!(std::mem::size_of::<TrainError>() <= 64, "{} bytes", std::mem::size_of::<TrainError>());
    }
}

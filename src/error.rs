//! The error type of the `panoster` binary: the library crates' errors, kept whole, and what the
//! subcommands themselves refuse; [`one_line`] is how `main` prints one (`a: b: c`).

/// Why a subcommand failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A device could not be chosen (`--device`): the autograd crate's error.
    #[error(transparent)]
    Autograd(#[from] autograd::Error),
    /// A SemanticKITTI scan, label or prediction file could not be read or written.
    #[error(transparent)]
    KittiFile(#[from] kitti::FileError),
    /// A SemanticKITTI value without meaning (a split name, a training id).
    #[error(transparent)]
    Kitti(#[from] kitti::KittiError),
    /// Scoring or post-processing failed.
    #[error(transparent)]
    Eval(#[from] eval::EvalError),
    /// The simulator failed (`panoster synth`).
    #[error(transparent)]
    Sim(#[from] sim::SimError),
    /// Training, inference or the data pipeline failed.
    #[error(transparent)]
    Train(#[from] train::TrainError),
    /// A picture could not be drawn or written (`panoster view`).
    #[error(transparent)]
    Render(#[from] crate::render::error::RenderError),
    /// A benchmark could not be built or run (`panoster bench`).
    #[error(transparent)]
    Bench(#[from] bench::BenchError),
    /// An option value or combination the subcommand refuses; the message names the option.
    #[error("{0}")]
    Usage(String),
    /// The worker threads could not be started.
    #[error("cannot start {threads} threads: {source}")]
    Threads {
        /// The number asked for (`all cores` when none was given).
        threads: String,
        /// The cause.
        #[source]
        source: rayon::ThreadPoolBuildError,
    },
    /// A failure inside `context` (a bench entry, an option), with the error that caused it.
    #[error("{context}: {source}")]
    Within {
        /// Who failed.
        context: String,
        /// The cause.
        #[source]
        source: Box<CliError>,
    },
}

impl CliError {
    /// This error (or another crate's) as the cause of a failure of `context`.
    pub fn within(context: impl Into<String>, source: impl Into<CliError>) -> Self {
        CliError::Within { context: context.into(), source: Box::new(source.into()) }
    }

    /// A JSON failure of `what` (the file and what was being done).
    pub fn json(what: impl Into<String>, source: serde_json::Error) -> Self {
        CliError::Train(train::TrainError::json(what, source))
    }
}

/// `Result` with [`CliError`] (another error type can be named as the second parameter).
pub type Result<T, E = CliError> = std::result::Result<T, E>;

/// The error and its causes on one line, `a: b: c`. The crates' messages already end with their cause
/// (`{context}: {source}`), so a cause is added only where the text so far does not already end with it.
pub fn one_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let s = c.to_string();
        if !text.ends_with(&s) {
            text.push_str(": ");
            text.push_str(&s);
        }
        cause = c.source();
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error whose message leaves its cause out, as `std::io::Error`'s wrappers often do.
    #[derive(Debug, thiserror::Error)]
    #[error("reading the scan")]
    struct Terse(#[source] std::io::Error);

    #[test]
    fn the_chain_is_one_line_without_repeats() {
        let io = std::io::Error::other("disk on fire");
        let e = CliError::within("bench matmul", train::TrainError::io("/x/a.bin", "cannot read", io));
        assert_eq!(one_line(&e), "bench matmul: /x/a.bin: cannot read: disk on fire");
        let terse = Terse(std::io::Error::other("short read"));
        assert_eq!(one_line(&terse), "reading the scan: short read");
    }
}

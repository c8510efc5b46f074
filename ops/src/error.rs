//! The error type of the point-cloud ops: which op or tensor failed and why, with the shapes or values.

/// An error from an `ops` function; the message names the op or tensor and the offending shapes/values.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OpsError {
    /// An op rejected its input (a wrong length, a non-finite point, an out-of-range index, ...).
    #[error("{op}: {message}")]
    Invalid {
        /// The op or structure that rejected its input (e.g. `kpconv`, `grid_subsample`).
        op: &'static str,
        /// What is wrong, naming the tensor and the shapes or values involved.
        message: String,
    },
}

impl OpsError {
    /// An error of `op` with `message`.
    pub(crate) fn new(op: &'static str, message: impl Into<String>) -> Self {
        OpsError::Invalid { op, message: message.into() }
    }

    /// What is wrong (the message without the op name).
    #[cfg(test)]
    pub(crate) fn message(&self) -> &str {
        match self {
            OpsError::Invalid { message, .. } => message,
        }
    }
}

/// Result of an `ops` function.
pub type Result<T> = std::result::Result<T, OpsError>;

/// Checks that every coordinate of `points` is finite; the error names the tensor and the first bad row.
pub(crate) fn check_finite_points<T: autograd::Float>(op: &'static str, tensor: &str, points: &[[T; 3]]) -> Result<()> {
    match points.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
        None => Ok(()),
        Some(i) => Err(OpsError::new(
            op,
            format!(
                "{tensor} row {i} of {} is not finite: ({}, {}, {})",
                points.len(),
                points[i][0],
                points[i][1],
                points[i][2]
            ),
        )),
    }
}

/// Checks that a flat row-major buffer holds `rows x cols` values; the error names the tensor and shapes.
pub(crate) fn check_len<T>(op: &'static str, tensor: &str, data: &[T], rows: usize, cols: usize) -> Result<()> {
    if rows.checked_mul(cols) == Some(data.len()) {
        Ok(())
    } else {
        Err(OpsError::new(
            op,
            format!("{tensor} has {} values, expected [{rows}, {cols}] = {}", data.len(), rows.saturating_mul(cols)),
        ))
    }
}

/// A point-cloud op's error on the tape: carried whole (same message; match `Error::Foreign` to get it back).
impl From<OpsError> for autograd::Error {
    fn from(e: OpsError) -> Self {
        autograd::Error::foreign(e)
    }
}

//! The error type of the point-cloud ops: which op or tensor failed and why, with the shapes or values.

use std::fmt;

/// An error from an `ops` function: the op (or tensor) name and a message with the offending shapes/values.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OpsError {
    /// The op or structure that rejected its input (e.g. `kpconv`, `grid_subsample`).
    pub op: &'static str,
    /// What is wrong, naming the tensor and the shapes or values involved.
    pub message: String,
}

impl OpsError {
    /// An error of `op` with `message`.
    pub fn new(op: &'static str, message: impl Into<String>) -> Self {
        OpsError { op, message: message.into() }
    }
}

impl fmt::Display for OpsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.op, self.message)
    }
}

impl std::error::Error for OpsError {}

/// Result of an `ops` function.
pub type Result<T> = std::result::Result<T, OpsError>;

/// Checks that every coordinate of `points` is finite; the error names the tensor and the first bad row.
pub fn check_finite_points<T: autograd::Float>(op: &'static str, tensor: &str, points: &[[T; 3]]) -> Result<()> {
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
pub fn check_len<T>(op: &'static str, tensor: &str, data: &[T], rows: usize, cols: usize) -> Result<()> {
    if rows.checked_mul(cols) == Some(data.len()) {
        Ok(())
    } else {
        Err(OpsError::new(
            op,
            format!("{tensor} has {} values, expected [{rows}, {cols}] = {}", data.len(), rows.saturating_mul(cols)),
        ))
    }
}

//! What a benchmark case is: a name, a group, a prepare step that builds its inputs, and the closure
//! that runs the measured work. The case lists (`autograd_cases`, `ops_cases`) are iterated by the
//! criterion benches (`cargo bench -p autograd`, `cargo bench -p ops`) and by `panoster bench`, so the
//! two harnesses time the same work at the same sizes.

use crate::Result;
use std::any::Any;
use std::path::PathBuf;

/// How large a case's inputs are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Size {
    /// The benchmark's sizes (point-cloud layers of 80,000 points, 64 x 2048 range images).
    Full,
    /// Small inputs, for a test that every case runs.
    Tiny,
}

/// What a case is prepared from: its size and where the real inputs are.
#[derive(Clone, Debug)]
pub struct Setup {
    /// How large the inputs are.
    pub size: Size,
    /// Dataset root whose first scan the scan-based cases use at [`Size::Full`] (a synthetic scan when
    /// `None`).
    pub scan_root: Option<PathBuf>,
    /// The PyTorch reference's saved cloud (`kpconv_torch_bench.py --save-inputs`): the KPConv cases
    /// also run on exactly its neighbour lists.
    pub torch_inputs: Option<PathBuf>,
}

impl Setup {
    /// Tiny inputs, synthetic only.
    #[cfg(test)]
    pub(crate) fn tiny() -> Self {
        Setup { size: Size::Tiny, scan_root: None, torch_inputs: None }
    }
}

/// A value of a case's `params` (the JSON `params` of `panoster bench`).
#[derive(Clone, Debug, PartialEq)]
pub enum Param {
    /// A size.
    Count(usize),
    /// Sizes (points per pyramid layer).
    Counts(Vec<usize>),
    /// A measured fraction or a length in metres.
    Real(f64),
    /// A label (`"y = A W"`, `"f32"`, the scan's path).
    Text(String),
}

impl From<usize> for Param {
    fn from(n: usize) -> Self {
        Param::Count(n)
    }
}

impl From<f64> for Param {
    fn from(x: f64) -> Self {
        Param::Real(x)
    }
}

impl From<f32> for Param {
    /// Through the shortest decimal that reads back as `x` (0.06, not 0.05999999865889549).
    fn from(x: f32) -> Self {
        Param::Real(x.to_string().parse().unwrap_or(f64::from(x)))
    }
}

impl From<&str> for Param {
    fn from(s: &str) -> Self {
        Param::Text(s.to_string())
    }
}

impl From<String> for Param {
    fn from(s: String) -> Self {
        Param::Text(s)
    }
}

impl From<Vec<usize>> for Param {
    fn from(v: Vec<usize>) -> Self {
        Param::Counts(v)
    }
}

/// What one run of a case amounts to, for a throughput figure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Work {
    /// Floating-point operations.
    Flops(f64),
    /// Bytes moved.
    Bytes(f64),
    /// Items processed (one scan), with their unit.
    Items(f64, &'static str),
}

/// What one run returns: kept alive until the harness has stopped its clock, then dropped.
pub(crate) type Output = Box<dyn Any>;

/// A case with its inputs built, ready to be timed.
pub struct Prepared {
    /// The `op` of `panoster bench`'s result row (`matmul`, `gather-rows-fwd-bwd`, `kpconv-fwd`).
    pub(crate) op: &'static str,
    /// The criterion id within its group (`y = A W 80000x64x960`).
    pub label: String,
    /// Sizes and settings.
    pub(crate) params: Vec<(&'static str, Param)>,
    /// The work of one run.
    pub work: Work,
    /// One run of the measured work.
    pub run: Box<dyn FnMut() -> Result<Output>>,
}

/// A named case: `panoster bench NAME` (or its `GROUP`) and the criterion group `NAME` run all of its
/// prepared inputs.
pub struct Case {
    /// The entry name (`matmul`, `kpconv-fwd`).
    pub name: &'static str,
    /// The `panoster bench` group it also runs under (`kpconv`, `salsanext`).
    pub(crate) group: &'static str,
    /// Criterion's samples per measurement and seconds of measurement.
    pub criterion: (usize, u64),
    /// Builds the case's inputs.
    pub prepare: fn(&Setup) -> Result<Vec<Prepared>>,
}

/// Every case of every list, in the order the harnesses run them.
pub fn all_cases() -> Vec<Case> {
    let mut all = crate::autograd_cases::autograd_cases();
    all.extend(crate::ops_cases::ops_cases());
    all
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_runs_once_at_a_tiny_size() {
        let mut ran = 0;
        let cases = all_cases();
        for (i, case) in cases.iter().enumerate() {
            assert!(!cases[..i].iter().any(|c| c.name == case.name), "case name {} twice", case.name);
            let prepared = (case.prepare)(&Setup::tiny()).unwrap_or_else(|e| panic!("{}: {e}", case.name));
            assert!(!prepared.is_empty(), "case {} has no input", case.name);
            for mut p in prepared {
                (p.run)().unwrap_or_else(|e| panic!("{} {}: {e}", case.name, p.label));
                ran += 1;
            }
        }
        // autograd: 6 GEMMs, 1 elementwise, 1 softmax, 2 gathers; ops: grid, pyramid, KPConv fwd and
        // fwd+bwd at 2 widths, 6 convolutions, 2 sizes of pool, shuffle and dropout.
        let linear = 3 * crate::autograd_cases::PAPER_LINEAR_SHAPES.len();
        assert_eq!(ran, (6 + linear + 1 + 1 + 2) + (1 + 1 + 2 + 2 + 6 + 3 * 2));
    }
}

//! bench-cases: what the benchmarks run on (the sample scan or a synthetic one, KPConv cases, the
//! PyTorch reference's saved clouds) and the one list of benchmark cases, shared by the criterion benches
//! and `panoster bench`, outside the library crates' public API.

pub mod autograd_cases;
pub mod case;
#[cfg(feature = "criterion")]
pub mod criterion_bench;
pub mod error;
pub mod image_cases;
pub mod kpconv_case;
pub mod ops_cases;
pub mod scan;

pub use case::{all_cases, Case, Param, Prepared, Setup, Size, Work};
pub use error::{BenchError, Result};
pub use kpconv_case::KpConvCase;
pub use scan::{first_sample_scan, scan_or_synthetic, synthetic_scan};

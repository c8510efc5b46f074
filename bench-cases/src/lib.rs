//! bench-cases: what the benchmarks run on (the sample scan or a synthetic one, KPConv cases, the
//! PyTorch reference's saved clouds), shared by the criterion benches and `panoster bench`, outside the
//! library crates' public API.

pub mod autograd_cases;
pub mod error;
pub mod kpconv_case;
pub mod scan;

pub use error::{BenchError, Result};
pub use kpconv_case::KpConvCase;
pub use scan::{first_sample_scan, scan_or_synthetic, synthetic_scan};

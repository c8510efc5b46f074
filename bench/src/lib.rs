//! bench: the benchmarks, at the leaf of the crates (nothing depends on it but the binary). One list of
//! per-op cases (`case.rs`: [`autograd_cases`], [`ops_cases`], `image_cases`) that both the criterion
//! benches (`cargo bench -p bench`) and `panoster bench` time, the whole-network, training-step and scoring
//! entries of `panoster bench` (`entries/`), the harness that runs and reports them ([`harness`]), the scan
//! they run on (`scan.rs`: the first real sample scan, or a simulated one) and the counting allocator that
//! measures their peak heap ([`alloc_stats`]) and the kernel's peak resident set (`rss.rs`).
//!
//! Public surface: for `panoster bench`, [`harness`] ([`harness::registry`], [`harness::select`],
//! [`harness::run`] with [`harness::BenchOptions`], giving [`harness::Measurement`]s) and
//! [`alloc_stats::CountingAlloc`]; for the criterion benches, the [`Case`] list ([`all_cases`],
//! [`autograd_cases`], [`ops_cases`]) with its [`Setup`], [`Prepared`] and [`Work`]; [`BenchError`].

pub mod alloc_stats;
pub mod autograd_cases;
mod case;
mod entries;
mod error;
pub mod harness;
mod image_cases;
mod kpconv_case;
pub mod ops_cases;
mod rss;
mod scan;

pub use case::{all_cases, Case, Param, Prepared, Setup, Size, Work};
pub use error::{BenchError, Result};
pub(crate) use kpconv_case::KpConvCase;

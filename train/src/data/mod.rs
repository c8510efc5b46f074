//! The input pipeline every network shares: which scans a split holds and reading them ([`source`]),
//! training targets of the full labels ([`targets`]), the background loader whose samples depend only on
//! the seed and the step, so a resumed run sees the same data ([`loader`]), the two pools of a fine-tune
//! with rehearsal ([`rehearsal`]), and the dataset statistics
//! cached in the run folder ([`stats`]). What a network makes of a scan is in its own folder
//! ([`crate::kpconv`], [`crate::range`]).

pub mod loader;
pub mod rehearsal;
pub mod source;
pub mod stats;
pub mod targets;

pub use loader::{scan_for_step, step_seed, DataRng, Loader};
pub use rehearsal::TrainPools;
pub use source::{labeled_scans, labeled_scans_if_any, read_raw, RawScan, Skipped};
pub use stats::DatasetStats;
pub use targets::targets_of_labels;

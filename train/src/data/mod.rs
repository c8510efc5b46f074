//! The input pipeline every network shares: which scans a split holds and reading them (`source`),
//! training targets of the full labels (`targets`), the background loader whose samples depend only on
//! the seed and the step, so a resumed run sees the same data (`loader`), the two pools of a fine-tune
//! with rehearsal (`rehearsal`), and the dataset statistics
//! cached in the run folder ([`stats`]). What a network makes of a scan is in its own folder
//! ([`crate::kpconv`], [`crate::range`]).

pub(crate) mod loader;
pub(crate) mod rehearsal;
pub(crate) mod source;
pub mod stats;
pub(crate) mod targets;

pub use loader::Loader;
pub(crate) use loader::{scan_for_step, step_seed, DataRng};
pub(crate) use rehearsal::TrainPools;
pub(crate) use source::labeled_scans_if_any;
pub use source::{labeled_scans, read_raw, RawScan, Skipped};
pub use stats::DatasetStats;
pub(crate) use targets::targets_of_labels;

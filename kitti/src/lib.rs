//! kitti: SemanticKITTI files. The label table (`labels`, `lut`), scan and label readers and writers
//! (`files`), the dataset layout and the standard split (`layout`), packing predictions into `.label`
//! values (`predictions`), and a scratch folder for tests and benchmarks (`scratch`).
//!
//! Public surface, all at the crate root (what `eval`, `sim`, `train`, `bench` and the binary use):
//! - files: [`Scan`], [`read_scan`] / [`parse_scan`], [`read_labels`] / [`parse_labels`], [`write_scan`],
//!   [`write_labels`] and [`write_atomic`] (a temporary file, then renamed), with [`FileError`];
//! - labels: [`NUM_TRAIN_IDS`], [`NUM_CLASSES`], [`NUM_THINGS`], [`CLASS_NAMES`], [`TRAIN_TO_RAW`], [`is_thing`],
//!   [`raw_to_train`], [`train_rgb`], [`pack_label`] / [`unpack_label`], and the raw-id table [`raw_lut`];
//! - layout: [`list_scans`] of [`ScanRef`]s, [`sequence_dir`], [`parse_split`]; [`prediction_labels`];
//! - [`TempDir`], and the errors [`KittiError`] and [`IoError`].

mod error;
mod files;
mod labels;
mod layout;
mod lut;
mod predictions;
mod scratch;

pub use error::{IoError, KittiError};
pub use files::*;
pub use labels::*;
pub use layout::*;
pub use lut::*;
pub use predictions::*;
pub use scratch::TempDir;

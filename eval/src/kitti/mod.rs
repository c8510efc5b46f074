//! SemanticKITTI files: the label table, scan/label readers and writers, the dataset layout and split.

mod files;
mod labels;
mod layout;
mod lut;
mod predictions;

pub use files::*;
pub use labels::*;
pub use layout::*;
pub use lut::*;
pub use predictions::*;

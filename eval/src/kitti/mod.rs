//! SemanticKITTI files: the label table, scan/label readers and writers, the dataset layout and split.

mod files;
mod labels;
mod layout;
mod lut;

pub use files::*;
pub use labels::*;
pub use layout::*;
pub use lut::*;

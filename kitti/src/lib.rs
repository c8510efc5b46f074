//! kitti: SemanticKITTI files. The label table (`labels`, `lut`), scan and label readers and writers
//! (`files`), the dataset layout and the standard split (`layout`), packing predictions into `.label`
//! values (`predictions`), and a scratch folder for tests and benchmarks ([`scratch`]).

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

//! PanosterS's training pipeline: range-image samples ([`sample`]), its training step ([`step`]),
//! predictions carried back to every raw point ([`predict`]) and the run ([`run`]) that `panoster train`
//! hands over to when `model.arch = "salsanext"`.

pub mod predict;
pub mod run;
pub mod sample;
pub mod step;

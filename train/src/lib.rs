//! train: training and inference of PanosterK and PanosterS.
//!
//! - [`run::run`] is `panoster train`: the run folder, the loop, the console ([`run`]'s three parts).
//! - [`infer::run`] is `panoster infer`: whole-scan predictions in the official layout.
//! - [`network`]: what the loop needs of a network, and the one place `model.arch` picks one; each
//!   network's side in its folder, [`kpconv`] (PanosterK) and [`range`] (PanosterS).
//! - [`data`]: the pipeline both share; [`config`]: the config and the embedded presets; [`step`]: one
//!   training step; [`batch`]: a step over several scans; [`distributed`]: data parallelism across ranks;
//!   [`state`]: checkpointed training state.

pub mod batch;
pub mod bn_recalibration;
pub mod checkpoint;
pub mod config;
mod curves;
pub mod data;
pub mod distributed;
pub mod error;
pub mod infer;
mod interrupt;
pub mod kpconv;
pub mod memory;
pub mod metrics;
pub mod network;
pub mod optim;
pub mod range;
pub mod run;
pub mod state;
pub mod step;
pub mod step_phases;
mod validate;

pub use error::{Context, Result, TrainError};

//! train: the data pipeline, training, inference and checkpoints.
//!
//! - [`run::run`] is `panoster train`: run folder, data, statistics, the loop, validation, checkpoints.
//! - [`infer::run`] is `panoster infer`: whole-scan predictions in the official layout.
//! - [`data`]: the input pipeline; [`step`]: one training step; [`batch`]: a step over several scans;
//!   [`distributed`]: data parallelism across ranks; [`state`]: checkpointed training state;
//!   [`network`]: what the loop needs of an architecture (PanosterK here, PanosterS in [`range`]).

pub mod batch;
pub mod bn_recalibration;
pub mod checkpoint;
pub mod config;
pub mod curves;
pub mod data;
pub mod distributed;
pub mod error;
pub mod infer;
pub mod interrupt;
pub mod kpconv;
pub mod metrics;
pub mod network;
pub mod optim;
pub mod range;
pub mod run;
pub mod state;
pub mod step;
pub mod step_phases;
pub mod validate;

pub use error::{Context, Result, TrainError};

//! train: training and inference of PanosterK and PanosterS.
//!
//! Public surface (what the binary, `bench`, the tests and the example use):
//! - [`run::run`] is `panoster train` ([`run::TrainOptions`] in, [`run::Outcome`] out): the run folder, the
//!   loop, the console; [`infer::run`] is `panoster infer`: whole-scan predictions in the official layout.
//! - [`config::TrainConfig`] and its presets; [`state::TrainState`] and [`checkpoint::load`]: what a run
//!   keeps; [`metrics::read_log`]: its log; [`memory::estimate`]: a step's memory before it runs.
//! - [`network::TrainNetwork`]: what the loop needs of a network; each network's side in its folder,
//!   [`kpconv`] (PanosterK's samples) and [`range`] (PanosterS's projection, samples and predictions).
//! - [`data`]: the pipeline both share; [`step::train_step`]: one training step; [`batch`]: a step over
//!   several scans; [`distributed`]: data parallelism across ranks; [`bn_recalibration`], [`optim`] and
//!   [`step_phases`] for the benchmarks and tests. The one place `model.arch` picks a network is inside.

pub mod batch;
pub mod bn_recalibration;
pub mod checkpoint;
pub mod config;
mod curves;
pub mod data;
pub mod distributed;
pub mod error;
pub mod infer;
pub mod infer_stages;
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

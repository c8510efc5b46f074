//! One training step on one scan: forward, the Panoster loss, backward, the finiteness checks, gradient
//! value clipping and the optimiser update (the work itself is in [`crate::batch`], of which this is the
//! batch of one). Nothing in the state changes unless the whole step succeeds, so a step that meets a NaN
//! leaves the network as it was after the previous step.

use crate::batch::batch_step;
use crate::config::TrainConfig;
use crate::data::{DatasetStats, Sample};
use crate::distributed::SingleProcess;
use crate::metrics::StepRecord;
use crate::network::TrainNetwork;
use crate::state::TrainState;
use model::loss::ScanTargets;

/// Why a step failed.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// A loss term or a gradient is NaN or infinite: the run must stop.
    NonFinite(String),
    /// Anything else (shapes, bad targets).
    Other(String),
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::NonFinite(m) | StepError::Other(m) => f.write_str(m),
        }
    }
}

/// The loss targets of a sample.
pub fn targets(sample: &Sample, cfg: &TrainConfig, stats: &DatasetStats) -> Result<ScanTargets, String> {
    let rule = cfg.loss.small_instance_rule();
    ScanTargets::new(&sample.train_ids, &sample.labels, &stats.class_weights, rule)
        .map_err(|e| format!("scan {:02}/{:06}: {e}", sample.sequence, sample.frame))
}

/// Runs step `state.step + 1` on the one scan `sample` (a batch of one, whatever `optim.batch_scans`
/// says) and updates `state` (weights, optimiser, batch-norm statistics, step) only when every loss term
/// and every gradient is finite. Batches and ranks: [`crate::batch::batch_step`].
pub fn train_step<M: TrainNetwork>(
    state: &mut TrainState<M>,
    sample: &M::Sample,
    cfg: &TrainConfig,
    stats: &DatasetStats,
) -> Result<StepRecord, StepError> {
    batch_step(state, std::slice::from_ref(sample), cfg, stats, &SingleProcess)
}

//! One training step on one scan: forward, the Panoster loss, backward, the finiteness checks, gradient
//! value clipping and the optimiser update (the work itself is in [`crate::batch`], of which this is the
//! batch of one). Nothing in the state changes unless the whole step succeeds, so a step that meets a NaN
//! leaves the network as it was after the previous step.

use crate::batch::batch_step;
use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::distributed::SingleProcess;
use crate::error::StepError;
use crate::metrics::StepRecord;
use crate::network::TrainNetwork;
use crate::state::TrainState;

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

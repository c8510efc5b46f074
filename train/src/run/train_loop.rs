//! The training loop: the steps from the state's step to `run.steps` (samples from the background loader,
//! this rank's pass, the exchange, the update), the metrics log, the periodic batch-norm recalibration and
//! validation with `best.safetensors`, the regular `last.safetensors`, Ctrl-C and a non-finite step, and the
//! final validation with `scores.json`.

use super::folder::RunFolder;
use super::report::Reporter;
use super::TrainOptions;
use crate::batch::{apply_update, exchange, scan_gradient, BatchSum, LocalSum};
use crate::bn_recalibration::recalibrate;
use crate::config::TrainConfig;
use crate::data::loader::Loader;
use crate::data::{DatasetStats, TrainPools};
use crate::distributed::{sample_index, shard, GradSync};
use crate::error::{Result, StepError, TrainError};
use crate::interrupt;
use crate::metrics::{MetricsLog, Record};
use crate::network::TrainNetwork;
use crate::state::TrainState;
use crate::validate::{record, spread, validate};
use eval::panoptic::Scores;
use kitti::ScanRef;
use std::time::Instant;

/// What the loop works with besides the state, the log and the console.
pub(crate) struct LoopContext<'a> {
    /// The resolved config.
    pub(crate) cfg: &'a TrainConfig,
    /// The dataset statistics (neighbour limits, class weights).
    pub(crate) stats: &'a DatasetStats,
    /// Where the checkpoints and scores go.
    pub(crate) folder: &'a RunFolder,
    /// The labelled training scans.
    pub(crate) train_scans: &'a [ScanRef],
    /// The labelled validation scans (none: validation off).
    pub(crate) valid_scans: &'a [ScanRef],
    /// The simulator scans mixed into the training samples (none without rehearsal).
    pub(crate) rehearsal_scans: &'a [ScanRef],
    /// The options of the run (progress, resume).
    pub(crate) opts: &'a TrainOptions,
    /// The other ranks (one process: [`crate::distributed::SingleProcess`]).
    pub(crate) sync: &'a dyn GradSync,
}

/// How the loop ended.
#[derive(Clone, Debug)]
pub(crate) enum LoopEnd {
    /// Ctrl-C: `last.safetensors` holds the step reached.
    Interrupted,
    /// Every step ran; the final validation's scores (rank 0 only).
    Finished(Option<Scores>),
}

/// Runs the steps of `state` to `run.steps`, logging to `log` (rank 0) and reporting to `report`; without
/// validation scans it validates never and ends with `last.safetensors` alone.
pub(crate) fn train_loop<M: TrainNetwork>(
    state: &mut TrainState<M>,
    ctx: &LoopContext,
    mut log: Option<&mut MetricsLog>,
    report: &mut Reporter,
) -> Result<LoopEnd> {
    let LoopContext { cfg, stats, folder, train_scans, valid_scans, rehearsal_scans, opts, sync } = *ctx;
    let lead = sync.rank() == 0;
    let total = cfg.run.steps;
    report.start_loop(state.step, total);
    // This rank's slots of every step's batch, as sample indices in the order they are trained on.
    let batch = cfg.optim.batch_scans;
    let slots = shard(batch, sync.ranks(), sync.rank())?;
    let local_scans = slots.len();
    let indices = (state.step..total).flat_map(move |s| slots.clone().map(move |b| sample_index(s, b, batch)));
    let pools = TrainPools::new(train_scans, rehearsal_scans, cfg);
    let calibration = pools.calibration(cfg.run.bn_recalibration_scans);
    let shared_stats = stats.clone();
    let make = move |i| pools.sample::<M>(&shared_stats, i);
    let mut loader = Loader::from_fn(make, cfg.data.prefetch, indices);
    let mut saved_step = if opts.resume { Some(state.step) } else { None };
    let periodic = spread(valid_scans, cfg.run.validate_scans);
    let validating = !valid_scans.is_empty();
    while state.step < total {
        let start = Instant::now();
        let local = local_pass_streamed(state, &mut loader, local_scans, ctx);
        let summed = exchange(local, sync, state.step + 1);
        let rec = match summed.and_then(|sum| apply_update(state, sum, cfg, start)) {
            Ok(r) => r,
            Err(StepError::NonFinite(m)) => {
                report.abandon();
                let kept = match saved_step {
                    Some(s) => format!("the last checkpoint {} (step {s}) is intact", folder.last().display()),
                    None => "no checkpoint had been written yet".into(),
                };
                return Err(TrainError::NonFinite(format!("{m}; {kept}. Try a lower optim.lr or check the data.")));
            }
            Err(StepError::Other(e)) => return Err(e),
        };
        if let Some(log) = log.as_deref_mut() {
            log.append(&Record::Train(rec.clone()))?;
        }
        report.step(&rec);
        let step = state.step;
        let last_step = step == total;
        if validating && cfg.run.validate_every > 0 && step.is_multiple_of(cfg.run.validate_every) && !last_step {
            // Every rank recalibrates (the running statistics must stay identical); rank 0 validates.
            recalibrate(&mut state.model, cfg, stats, &calibration)?;
            if lead {
                let v = validate(&state.model, cfg, stats, &periodic, opts.progress)?;
                report.validation(step, &v);
                if let Some(log) = log.as_deref_mut() {
                    log.append(&Record::Valid(record(step, &v)))?;
                }
                keep_best(state, ctx, &v.scores, step, report)?;
            }
        }
        if interrupted_anywhere(sync)? {
            if lead {
                state.save(&folder.last(), cfg, stats, None)?;
            }
            report.interrupted(step, &folder.last(), folder.dir());
            return Ok(LoopEnd::Interrupted);
        }
        if step.is_multiple_of(cfg.run.checkpoint_every) && !last_step {
            if lead {
                state.save(&folder.last(), cfg, stats, None)?;
            }
            saved_step = Some(step);
        }
    }
    drop(loader);
    report.finish_loop();
    recalibrate(&mut state.model, cfg, stats, &calibration)?;
    if !lead {
        return Ok(LoopEnd::Finished(None));
    }
    if !validating {
        state.save(&folder.last(), cfg, stats, None)?;
        report.unvalidated(&folder.last());
        return Ok(LoopEnd::Finished(None));
    }
    let v = validate(&state.model, cfg, stats, valid_scans, opts.progress)?;
    report.validation(state.step, &v);
    if let Some(log) = log {
        log.append(&Record::Valid(record(state.step, &v)))?;
    }
    let s = v.scores;
    keep_best(state, ctx, &s, state.step, report)?;
    let json = s.to_json();
    state.save(&folder.last(), cfg, stats, Some(&json))?;
    folder.write_scores(&json)?;
    Ok(LoopEnd::Finished(Some(s)))
}

/// This rank's `scans` scans of the next step, each taken from `loader`, trained on and added before the
/// next is taken: a step holds one scan's sample and tape, whatever the batch. A sample that cannot be read is this rank's failure of the step, told to the
/// other ranks by the exchange.
fn local_pass_streamed<M: TrainNetwork>(
    state: &TrainState<M>,
    loader: &mut Loader<M::Sample>,
    scans: usize,
    ctx: &LoopContext,
) -> Result<BatchSum, StepError> {
    let step = state.step + 1;
    let mut sum = LocalSum::default();
    for _ in 0..scans {
        let sample = loader.next_sample().map_err(|e| StepError::Other(e.within(format!("step {step}"))))?;
        let g = scan_gradient(state, &sample, ctx.cfg, ctx.stats, step)?;
        drop(sample);
        sum.add(g, step)?;
    }
    sum.finish(step)
}

/// Whether Ctrl-C reached any rank (all ranks stop at the same step; one process asks nobody).
fn interrupted_anywhere(sync: &dyn GradSync) -> Result<bool> {
    let here = interrupt::requested();
    if sync.ranks() == 1 {
        return Ok(here);
    }
    let all = sync.all_gather_bytes(&[here as u8])?;
    Ok(all.iter().any(|b| b.first() == Some(&1)))
}

/// Saves `best.safetensors` when `s` beats the best PQ so far.
fn keep_best<M: TrainNetwork>(
    state: &mut TrainState<M>,
    ctx: &LoopContext,
    s: &Scores,
    step: u64,
    report: &Reporter,
) -> Result<()> {
    if state.best.is_none_or(|(pq, _)| s.pq > pq) {
        state.best = Some((s.pq, step));
        state.save(&ctx.folder.best(), ctx.cfg, ctx.stats, Some(&s.to_json()))?;
        report.new_best(s.pq, &ctx.folder.best());
    }
    Ok(())
}

//! One training step: forward on one scan, the Panoster loss, backward, the finiteness checks, gradient
//! value clipping and the optimiser update. Nothing in the state changes unless the whole step succeeds,
//! so a step that meets a NaN leaves the network as it was after the previous step.

use crate::config::TrainConfig;
use crate::data::{DatasetStats, Sample};
use crate::metrics::StepRecord;
use crate::optim::clip_grad_values;
use crate::state::TrainState;
use autograd::{Tape, Tensor};
use model::loss::{panoster_loss, ScanTargets};
use model::Mode;
use std::time::Instant;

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

fn describe(v: f64) -> &'static str {
    if v.is_nan() {
        "NaN"
    } else {
        "infinite"
    }
}

/// Runs step `state.step + 1` on `sample` and updates `state` (weights, optimiser, batch-norm statistics,
/// step) only when every loss term and every gradient is finite.
pub fn train_step(
    state: &mut TrainState,
    sample: &Sample,
    cfg: &TrainConfig,
    stats: &DatasetStats,
) -> Result<StepRecord, StepError> {
    let start = Instant::now();
    let step = state.step + 1;
    let other = |e: String| StepError::Other(format!("step {step}: {e}"));
    let t = targets(sample, cfg, stats).map_err(other)?;
    let tape = Tape::<f32>::new();
    let out = state
        .model
        .forward(Some(&tape), &sample.pyramid, &sample.features, Mode::Train)
        .map_err(|e| other(e.to_string()))?;
    let terms = panoster_loss(&out.sem_logits, &out.inst_logits, &t, &cfg.loss).map_err(|e| other(e.to_string()))?;
    let total = terms.total.value().data()[0] as f64;
    for (name, v) in [
        ("cross_entropy", terms.cross_entropy),
        ("lovasz", terms.lovasz),
        ("impurity", terms.impurity),
        ("fragmentation", terms.fragmentation),
        ("total", total),
    ] {
        if !v.is_finite() {
            return Err(StepError::NonFinite(format!(
                "step {step} (scan {:02}/{:06}): the loss term '{name}' is {}; stopped before updating the weights",
                sample.sequence,
                sample.frame,
                describe(v)
            )));
        }
    }
    let grads = tape.backward(&terms.total).map_err(|e| other(e.to_string()))?;
    let named = out.params.gradients(state.model.params(), &grads);
    drop(grads);
    let buffer_updates = out.buffer_updates;
    drop(out.params);
    let mut g: Vec<Tensor<f32>> = Vec::with_capacity(named.len());
    for (id, grad) in named {
        if !grad.all_finite() {
            let bad = grad.data().iter().find(|v| !v.is_finite()).copied().unwrap_or(f32::NAN);
            return Err(StepError::NonFinite(format!(
                "step {step} (scan {:02}/{:06}): the gradient of '{}' holds a {} value (loss terms were finite: \
                 total {total}); stopped before updating the weights",
                sample.sequence,
                sample.frame,
                state.model.params().get(id).name,
                describe(bad as f64)
            )));
        }
        g.push(grad);
    }
    let clipped = clip_grad_values(&mut g, cfg.optim.grad_clip as f32);
    let lr = cfg.lr_at(state.step);
    let (ids, mut values): (Vec<_>, Vec<_>) = state.trainable_values().into_iter().unzip();
    state.optimizer.step(lr, &mut values, &g).map_err(other)?;
    let store = state.model.params_mut();
    for (id, v) in ids.into_iter().zip(values) {
        store.set(id, v).map_err(|e| other(e.to_string()))?;
    }
    state.model.apply_buffer_updates(buffer_updates).map_err(|e| other(e.to_string()))?;
    state.step = step;
    Ok(StepRecord {
        step,
        sequence: sample.sequence,
        frame: sample.frame,
        loss: total,
        cross_entropy: terms.cross_entropy,
        lovasz: terms.lovasz,
        impurity: terms.impurity,
        fragmentation: terms.fragmentation,
        lr,
        points: sample.len(),
        objects: terms.objects,
        clipped,
        seconds: start.elapsed().as_secs_f64(),
    })
}

//! One PanosterS training step: forward on the range image, the Panoster loss over the valid pixels (the
//! same `model::loss` as PanosterK), backward, finiteness checks, gradient clipping and the update. The
//! state changes only when the whole step succeeds.

use super::sample::RangeSample;
use crate::config::TrainConfig;
use crate::data::step_seed;
use crate::metrics::StepRecord;
use crate::optim::Optimizer;
use crate::state::{apply_gradients, new_optimizer};
use crate::step::StepError;
use autograd::{Tape, Tensor};
use model::loss::{panoster_loss, ScanTargets};
use model::{Mode, PanosterS};
use std::time::Instant;

/// PanosterS's training state.
pub struct RangeState {
    /// The network.
    pub model: PanosterS<f32>,
    /// The optimiser.
    pub optimizer: Box<dyn Optimizer + Send + Sync>,
    /// Steps completed.
    pub step: u64,
}

impl RangeState {
    /// A fresh network (seeded by `cfg.run.seed`) and optimiser at step 0.
    pub fn new(cfg: &TrainConfig) -> Result<Self, String> {
        let model = PanosterS::<f32>::new(&cfg.salsanext, cfg.run.seed).map_err(|e| e.to_string())?;
        let optimizer = new_optimizer(cfg, model.params());
        Ok(RangeState { model, optimizer, step: 0 })
    }
}

/// Runs step `state.step + 1` on `sample` with the 19 `class_weights`.
pub fn range_train_step(
    state: &mut RangeState,
    sample: &RangeSample,
    cfg: &TrainConfig,
    class_weights: &[f64],
) -> Result<StepRecord, StepError> {
    let start = Instant::now();
    let step = state.step + 1;
    let what = format!("step {step} (scan {:02}/{:06})", sample.sequence, sample.frame);
    let other = |e: String| StepError::Other(format!("{what}: {e}"));
    let rule = cfg.loss.small_instance_rule();
    let targets =
        ScanTargets::new(&sample.train_ids, &sample.labels, class_weights, rule).map_err(|e| other(e.to_string()))?;
    let tape = Tape::<f32>::new();
    let seed = Some(step_seed(cfg.run.seed ^ 0xD50F, step));
    let out =
        state.model.forward(Some(&tape), &sample.image.input, Mode::Train, seed).map_err(|e| other(e.to_string()))?;
    let sem = out.sem_logits.gather_rows(&sample.valid).map_err(|e| other(e.to_string()))?;
    let inst = out.inst_logits.gather_rows(&sample.valid).map_err(|e| other(e.to_string()))?;
    let terms = panoster_loss(&sem, &inst, &targets, &cfg.loss).map_err(|e| other(e.to_string()))?;
    let total = terms.total.value().data()[0] as f64;
    if !total.is_finite() {
        return Err(StepError::NonFinite(format!(
            "{what}: the total loss is {total}; stopped before updating the weights"
        )));
    }
    let grads = tape.backward(&terms.total).map_err(|e| other(e.to_string()))?;
    let named = out.params.gradients(state.model.params(), &grads);
    drop(grads);
    let mut g: Vec<Tensor<f32>> = Vec::with_capacity(named.len());
    for (id, grad) in named {
        if !grad.all_finite() {
            let name = &state.model.params().get(id).name;
            return Err(StepError::NonFinite(format!("{what}: the gradient of '{name}' is not finite; weights kept")));
        }
        g.push(grad);
    }
    let (clipped, lr) =
        apply_gradients(state.model.params_mut(), state.optimizer.as_mut(), &mut g, cfg, state.step).map_err(other)?;
    state.model.apply_buffer_updates(out.buffer_updates).map_err(|e| other(e.to_string()))?;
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
        points: sample.valid.len(),
        objects: terms.objects,
        clipped,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::RawScan;
    use crate::range::predict::predict_points;
    use crate::range::sample::range_sample;
    use crate::range_knn::KnnConfig;

    #[test]
    fn a_small_panoster_s_learns_a_scan_and_predicts_every_point() {
        let mut cfg = TrainConfig::tiny_s();
        cfg.salsanext.base_channels = 4;
        (cfg.salsanext.height, cfg.salsanext.width) = (16, 128);
        cfg.optim.lr = 0.05;
        let (scan, labels) = crate::synth::simulate_scan(1, &Default::default());
        let raw = RawScan { xyz: scan.xyz, remission: scan.remission, labels };
        let sample = range_sample(&raw, &cfg, None, (0, 1)).unwrap();
        assert!(sample.valid.len() > 1000 && sample.train_ids.len() == sample.valid.len());
        let mut state = RangeState::new(&cfg).unwrap();
        let weights = vec![1.0; model::loss::NUM_CLASSES];
        let losses: Vec<f64> =
            (0..8).map(|_| range_train_step(&mut state, &sample, &cfg, &weights).unwrap().loss).collect();
        assert_eq!(state.step, 8);
        assert!(losses[7] < 0.9 * losses[0], "loss {losses:?}");
        for knn in [None, Some(&KnnConfig::default())] {
            let p = predict_points(&state.model, &sample, knn).unwrap();
            assert_eq!((p.semantic.len(), p.instance.len()), (raw.xyz.len(), raw.xyz.len()));
            assert!(p.semantic.iter().all(|&c| c <= 19));
            assert!(p.semantic.iter().zip(&p.instance).all(|(&c, &i)| i == 0 || model::loss::is_thing(c as u32)));
        }
    }
}

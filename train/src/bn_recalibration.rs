//! Batch-norm statistics re-estimated for the current weights before each validation ("precise BN").
//!
//! Why: training normalises with each scan's own statistics, evaluation with the running statistics, an
//! exponential average with momentum 0.02 (KPConv) over the last ~50 steps, taken while the weights were
//! still moving. Measured on the real-scan overfitting run (tiny, step 300): layer-0 accuracy 98.6% with
//! batch statistics but 83.7% with the running ones. So before validating, every running mean and variance
//! is replaced by the average over a fixed set of training scans of the batch statistics the current
//! weights produce (no augmentation, no tape). Training itself never reads the running statistics (it
//! normalises with batch statistics), so this changes no training loss and a resumed run stays bit for bit.

use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::error::Result;
use crate::network::TrainNetwork;
use autograd::Tensor;
use kitti::ScanRef;
use model::ParamId;
use std::collections::BTreeMap;

/// Replaces the running statistics of `model` by the mean batch statistics over `scans`.
pub fn recalibrate<M: TrainNetwork>(
    model: &mut M,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    scans: &[ScanRef],
) -> Result<()> {
    let Some(first) = scans.first() else {
        return Ok(());
    };
    // The running-statistics updates of one training-mode pass (no tape).
    let updates = |m: &M, s: &ScanRef| m.calibration_updates(s, cfg, stats);
    // The running statistics are the buffers a training pass updates: zero them, so that an update
    // `(1 - m) running + m batch` yields `m batch` exactly.
    let mut zeroed = model.clone();
    for (id, _) in updates(&zeroed, first)? {
        let shape = zeroed.params().value(id).shape().to_vec();
        zeroed.params_mut().set(id, Tensor::zeros(&shape))?;
    }
    let mut sums: BTreeMap<ParamId, Vec<f64>> = BTreeMap::new();
    for s in scans {
        accumulate(&mut sums, updates(&zeroed, s)?);
    }
    let n = scans.len() as f64;
    let momentum = model.bn_momentum();
    for (id, sum) in sums {
        let shape = model.params().value(id).shape().to_vec();
        let v: Vec<f32> = sum.iter().map(|s| (s / momentum / n) as f32).collect();
        let t = Tensor::new(v, &shape)?;
        model.params_mut().set(id, t)?;
    }
    Ok(())
}

fn accumulate(sums: &mut BTreeMap<ParamId, Vec<f64>>, updates: Vec<(ParamId, Tensor<f32>)>) {
    for (id, t) in updates {
        let e = sums.entry(id).or_insert_with(|| vec![0.0; t.numel()]);
        for (a, &v) in e.iter_mut().zip(t.data()) {
            *a += v as f64;
        }
    }
}

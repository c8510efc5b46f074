//! What the training loop, the validation and `panoster infer` need of an architecture, so that one loop
//! (batches, resume, checkpoints, validation with and without post-processing) serves PanosterK and
//! PanosterS alike. PanosterK's side is here; PanosterS's is `range::network`.

use crate::config::TrainConfig;
use crate::data::loader::{eval_sample, train_sample};
use crate::data::{DatasetStats, RawScan};
use crate::error::{Context, Result, TrainError};
use crate::predict::{predict_layer0, to_raw_points, PointPredictions};
use crate::step::targets;
use crate::step_phases::{lap, Phase};
use autograd::{no_grad, Tape};
use eval::kitti::ScanRef;
use model::loss::{panoster_loss, LossTerms};
use model::nn::context::BufferUpdates;
use model::{Bound, Mode, Network, PanosterK};
use std::collections::BTreeSet;
use std::time::Instant;

/// A training forward pass of one scan with its loss.
pub struct ScanForward {
    /// The loss terms (the total to backpropagate).
    pub terms: LossTerms<f32>,
    /// The parameter values used: the tape's leaves.
    pub params: Bound<f32>,
    /// Proposed batch-norm running statistics.
    pub buffer_updates: BufferUpdates<f32>,
    /// (sequence, frame) of the scan.
    pub scan: (u32, u32),
    /// Points the loss covered (PanosterK's layer-0 points, PanosterS's valid pixels).
    pub points: usize,
}

/// Whole-scan predictions, carried to every raw point, for validation and inference.
pub struct ScanPrediction {
    /// The scan as read (labels when asked for).
    pub raw: RawScan,
    /// Training id and instance id of every raw point.
    pub points: PointPredictions,
    /// Distinct instance ids on the network's own points (layer-0 points, pixels) predicted as things.
    pub clusters: usize,
    /// Ground-truth thing objects among the network's own points (0 without labels).
    pub objects: usize,
    /// Seconds of the forward pass.
    pub forward_seconds: f64,
}

/// An architecture the training loop can train, checkpoint, validate and infer with.
pub trait TrainNetwork: Network<f32> + Clone + Send + Sync + Sized + 'static {
    /// What the loader prepares for one training scan.
    type Sample: Send + Sync + 'static;
    /// Name in the progress lines.
    const NAME: &'static str;
    /// `format` metadata of its checkpoints.
    const FORMAT: &'static str;

    /// A freshly initialised network (seeded by `cfg.run.seed`).
    fn from_config(cfg: &TrainConfig) -> Result<Self>;

    /// The training sample of sample index `index` (a pure function of the seed and the index).
    fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, stats: &DatasetStats, index: u64) -> Result<Self::Sample>;

    /// Forward pass of `sample` on `tape` in training mode and its Panoster loss, at 1-based `step`.
    fn forward_loss(
        &self,
        tape: &Tape<f32>,
        sample: &Self::Sample,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        step: u64,
    ) -> Result<ScanForward>;

    /// Predictions for every raw point of `scan` (no tape, evaluation mode); labels read when `with_labels`.
    fn predict_scan(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        with_labels: bool,
    ) -> Result<ScanPrediction>;

    /// The running-statistics proposals of one training-mode pass over the whole, unaugmented scan (no
    /// tape): what batch-norm recalibration averages.
    fn calibration_updates(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
    ) -> Result<BufferUpdates<f32>>;

    /// The batch-norm momentum m of the running-statistics update `(1 - m) running + m batch`.
    fn bn_momentum(&self) -> f64;
}

/// Distinct non-zero ids of `ids`.
pub fn distinct_nonzero(ids: impl IntoIterator<Item = u32>) -> usize {
    ids.into_iter().filter(|&i| i != 0).collect::<BTreeSet<_>>().len()
}

impl TrainNetwork for PanosterK<f32> {
    type Sample = crate::data::Sample;
    const NAME: &'static str = "PanosterK";
    const FORMAT: &'static str = "panoster-train-v1";

    fn from_config(cfg: &TrainConfig) -> Result<Self> {
        PanosterK::new(&cfg.model, cfg.run.seed).map_err(TrainError::from)
    }

    fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, stats: &DatasetStats, index: u64) -> Result<Self::Sample> {
        train_sample(scans, cfg, &cfg.model.pyramid_config(stats.neighbor_limits.clone()), index)
    }

    fn forward_loss(
        &self,
        tape: &Tape<f32>,
        sample: &Self::Sample,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        step: u64,
    ) -> Result<ScanForward> {
        let mut clock = Instant::now();
        let t = targets(sample, cfg, stats)?;
        let out = self.forward(Some(tape), &sample.geometry, &sample.features, Mode::Train)?;
        lap(Phase::Forward, &mut clock);
        let terms = panoster_loss(&out.sem_logits, &out.inst_logits, &t, &cfg.loss_at(step))?;
        lap(Phase::Losses, &mut clock);
        Ok(ScanForward {
            terms,
            params: out.params,
            buffer_updates: out.buffer_updates,
            scan: (sample.sequence, sample.frame),
            points: sample.len(),
        })
    }

    fn predict_scan(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        with_labels: bool,
    ) -> Result<ScanPrediction> {
        let pyramid = cfg.model.pyramid_config(stats.neighbor_limits.clone());
        let (sample, raw) = eval_sample(scan, cfg, &pyramid, with_labels)?;
        let t = Instant::now();
        let layer0 = predict_layer0(self, &sample)?;
        let forward_seconds = t.elapsed().as_secs_f64();
        let clusters = distinct_nonzero(layer0.instance.iter().copied());
        let objects = distinct_nonzero(sample.instance_ids.iter().copied());
        let points = to_raw_points(sample.sensor_points(), &layer0, &raw.xyz)?;
        Ok(ScanPrediction { raw, points, clusters, objects, forward_seconds })
    }

    fn calibration_updates(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
    ) -> Result<BufferUpdates<f32>> {
        let pyramid = cfg.model.pyramid_config(stats.neighbor_limits.clone());
        let (sample, _) = eval_sample(scan, cfg, &pyramid, false)?;
        let _g = no_grad();
        let out = self.forward(None, &sample.geometry, &sample.features, Mode::Train);
        Ok(out.with_context(|| format!("batch-norm recalibration on {}", scan.velodyne.display()))?.buffer_updates)
    }

    fn bn_momentum(&self) -> f64 {
        model::nn::batch_norm::BN_MOMENTUM
    }
}

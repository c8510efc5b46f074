//! PanosterK's side of [`TrainNetwork`]: point samples with their pyramid, the loss over the layer-0
//! points, predictions carried to every raw point by the nearest layer-0 point, and the calibration pass.

use super::predict::{predict_layer0, to_raw_points};
use super::sample::{eval_sample, eval_sample_timed, train_sample, Sample};
use super::stats::{kpconv_stats, kpconv_stats_key};
use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::error::{Context, Result, TrainError};
use crate::infer_stages::{lap_seconds, InferStages};
use crate::memory::ScanBytes;
use crate::network::{distinct_nonzero, ScanForward, ScanPrediction, TrainNetwork};
use crate::step_phases::{lap, Phase};
use autograd::{no_grad, Tape};
use kitti::ScanRef;
use model::loss::{panoster_loss, ScanTargets};
use model::nn::context::BufferUpdates;
use model::{Mode, Network, PanosterK};
use std::path::Path;
use std::time::Instant;

/// The loss targets of a sample.
pub fn targets(sample: &Sample, cfg: &TrainConfig, stats: &DatasetStats) -> Result<ScanTargets> {
    let rule = cfg.loss.small_instance_rule();
    ScanTargets::new(&sample.train_ids, &sample.labels, &stats.class_weights, rule)
        .with_context(|| format!("scan {:02}/{:06}", sample.sequence, sample.frame))
}

impl TrainNetwork for PanosterK<f32> {
    type Sample = Sample;
    const NAME: &'static str = "PanosterK";
    const FORMAT: &'static str = "panoster-train-v1";
    const POINTS_PER_SCAN: &'static str = "points per scan after subsampling";
    const ESTIMATE_BASIS: &'static str =
        "PanosterK counts the tape at data.max_points, the most a scan has; the run prints it again at the dataset's mean";

    fn validate_config(_cfg: &TrainConfig) -> Result<()> {
        // The `[model]` table, PanosterK's, is checked for every config.
        Ok(())
    }

    fn from_config(cfg: &TrainConfig) -> Result<Self> {
        PanosterK::new(cfg.kpconv()?, cfg.run.seed).map_err(TrainError::from)
    }

    fn planned_parameters(cfg: &TrainConfig) -> usize {
        cfg.model.parameter_count()
    }

    fn scan_bytes(cfg: &TrainConfig, stats: Option<&DatasetStats>) -> Result<ScanBytes> {
        let cap = cfg.data.max_points as f64;
        let points = stats.map_or(cap, |s| s.mean_points.min(cap));
        let (shares, limits) = stats.map_or((&[][..], &[][..]), |s| (&s.layer_shares[..], &s.neighbor_limits[..]));
        Ok(super::memory::scan_bytes(cfg.kpconv()?, points, shares, limits))
    }

    fn describe(&self, _cfg: &TrainConfig) -> Vec<String> {
        let running: usize = self
            .params()
            .named_tensors()
            .into_iter()
            .filter(|(name, _)| name.ends_with(".running_mean") || name.ends_with(".running_var"))
            .map(|(_, t)| t.numel())
            .sum();
        let values = self.num_parameters() + running;
        vec![
            format!("parameters: {} trainable scalars", self.num_parameters()),
            format!("buffers (batch-norm statistics, kernel points): {} scalars", self.params().num_buffer()),
            format!(
                "summed across ranks per step (gradients + batch-norm running statistics): {values} f32 = {:.1} MB",
                values as f64 * 4.0 / 1e6
            ),
        ]
    }

    fn stats_key(root: &Path, scans: &[ScanRef], cfg: &TrainConfig) -> Result<String> {
        kpconv_stats_key(root, scans, cfg)
    }

    fn dataset_stats(root: &Path, scans: &[ScanRef], cfg: &TrainConfig, progress: bool) -> Result<DatasetStats> {
        kpconv_stats(root, scans, cfg, progress)
    }

    fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, stats: &DatasetStats, index: u64) -> Result<Self::Sample> {
        train_sample(scans, cfg, &cfg.kpconv()?.pyramid_config(stats.neighbor_limits.clone()), index)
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
        let pyramid = cfg.kpconv()?.pyramid_config(stats.neighbor_limits.clone());
        let mut st = InferStages::default();
        let (sample, raw) = eval_sample_timed(scan, cfg, &pyramid, with_labels, &mut st)?;
        let mut t = Instant::now();
        // The fusion runs inside the forward: the instance branch's last layer needs the classes first.
        let layer0 = predict_layer0(self, &sample)?;
        st.forward_s = lap_seconds(&mut t);
        let clusters = distinct_nonzero(layer0.instance.iter().copied());
        let objects = distinct_nonzero(sample.instance_ids.iter().copied());
        let points = to_raw_points(sample.sensor_points(), &layer0, &raw.xyz, cfg.kpconv()?.first_dl as f32)?;
        st.to_points_s = lap_seconds(&mut t);
        Ok(ScanPrediction { raw, points, clusters, objects, stages: st })
    }

    fn calibration_updates(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        stats: &DatasetStats,
    ) -> Result<BufferUpdates<f32>> {
        let pyramid = cfg.kpconv()?.pyramid_config(stats.neighbor_limits.clone());
        let (sample, _) = eval_sample(scan, cfg, &pyramid, false)?;
        let _g = no_grad();
        let out = self.forward(None, &sample.geometry, &sample.features, Mode::Train);
        Ok(out.with_context(|| format!("batch-norm recalibration on {}", scan.velodyne.display()))?.buffer_updates)
    }

    fn bn_momentum(&self) -> f64 {
        model::nn::batch_norm::BN_MOMENTUM
    }
}

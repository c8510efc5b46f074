//! PanosterS's side of [`TrainNetwork`]: range-image samples, the loss over the valid pixels, predictions
//! carried to every raw point by the kNN vote, and the batch-norm calibration pass.

use super::knn::KnnConfig;
use super::predict::{forward_pixels, fuse_pixels, pixels_to_points};
use super::sample::{range_sample, RangeSample};
use super::stats::{pixel_stats, range_stats_key};
use crate::config::TrainConfig;
use crate::data::{read_raw, scan_for_step, step_seed, DatasetStats};
use crate::data::{targets_of_labels, DataRng};
use crate::error::{Context, Result, TrainError};
use crate::infer_stages::{lap_seconds, InferStages};
use crate::memory::ScanBytes;
use crate::network::{distinct_nonzero, ScanForward, ScanPrediction, TrainNetwork};
use autograd::{no_grad, Tape};
use kitti::ScanRef;
use model::loss::{panoster_loss, ScanTargets};
use model::nn::context::BufferUpdates;
use model::{Mode, Network, PanosterS};
use rand::SeedableRng;
use std::path::Path;
use std::time::Instant;

/// Salt of the Dropout2d seeds (distinct from the augmentation's, which uses the same sample index).
const DROPOUT_SALT: u64 = 0xD50F;

impl TrainNetwork for PanosterS<f32> {
    type Sample = RangeSample;
    const NAME: &'static str = "PanosterS";
    const FORMAT: &'static str = "panoster-train-s-v1";
    const POINTS_PER_SCAN: &'static str = "valid pixels per scan";
    const ESTIMATE_BASIS: &'static str = "PanosterS counts the tape of the whole image, whatever the scan";

    fn validate_config(cfg: &TrainConfig) -> Result<()> {
        cfg.salsanext()?.validate().context("[model]")
    }

    fn from_config(cfg: &TrainConfig) -> Result<Self> {
        PanosterS::new(cfg.salsanext()?, cfg.run.seed).map_err(TrainError::from)
    }

    fn planned_parameters(cfg: &TrainConfig) -> usize {
        cfg.model.parameter_count()
    }

    fn scan_bytes(cfg: &TrainConfig, _stats: Option<&DatasetStats>) -> Result<ScanBytes> {
        Ok(super::memory::scan_bytes(cfg.salsanext()?))
    }

    fn describe(&self, _cfg: &TrainConfig) -> Vec<String> {
        let s = self.config();
        vec![
            format!("network: PanosterS (SalsaNext) on {} x {} range images", s.height, s.width),
            format!("parameters: {} trainable scalars", self.num_parameters()),
            format!("buffers (batch-norm statistics): {} scalars", self.params().num_buffer()),
        ]
    }

    fn stats_key(root: &Path, scans: &[ScanRef], cfg: &TrainConfig) -> Result<String> {
        range_stats_key(root, scans, cfg)
    }

    fn dataset_stats(root: &Path, scans: &[ScanRef], cfg: &TrainConfig, progress: bool) -> Result<DatasetStats> {
        pixel_stats(root, scans, cfg, progress)
    }

    fn train_sample(scans: &[ScanRef], cfg: &TrainConfig, _stats: &DatasetStats, index: u64) -> Result<RangeSample> {
        let s = &scans[scan_for_step(cfg.run.seed, index, scans.len())];
        let raw = read_raw(s, true)?;
        let mut rng = DataRng::seed_from_u64(step_seed(cfg.run.seed, index));
        let mut sample = range_sample(&raw, cfg, Some(&mut rng), (s.sequence, s.frame))?;
        sample.dropout_seed = step_seed(cfg.run.seed ^ DROPOUT_SALT, index);
        Ok(sample)
    }

    fn forward_loss(
        &self,
        tape: &Tape<f32>,
        sample: &RangeSample,
        cfg: &TrainConfig,
        stats: &DatasetStats,
        step: u64,
    ) -> Result<ScanForward> {
        let mut clock = std::time::Instant::now();
        let what = format!("scan {:02}/{:06}", sample.sequence, sample.frame);
        let err = |e: autograd::Error| TrainError::from(e).within(what.as_str());
        let rule = cfg.loss.small_instance_rule();
        let targets = ScanTargets::new(&sample.train_ids, &sample.labels, &stats.class_weights, rule).map_err(err)?;
        let out = self.forward(Some(tape), &sample.image.input, Mode::Train, Some(sample.dropout_seed)).map_err(err)?;
        let sem = out.sem_logits.gather_rows(&sample.valid).map_err(err)?;
        let inst = out.inst_logits.gather_rows(&sample.valid).map_err(err)?;
        crate::step_phases::lap(crate::step_phases::Phase::Forward, &mut clock);
        let terms = panoster_loss(&sem, &inst, &targets, &cfg.loss_at(step)).map_err(err)?;
        crate::step_phases::lap(crate::step_phases::Phase::Losses, &mut clock);
        Ok(ScanForward {
            terms,
            params: out.params,
            buffer_updates: out.buffer_updates,
            scan: (sample.sequence, sample.frame),
            points: sample.valid.len(),
        })
    }

    fn predict_scan(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        _stats: &DatasetStats,
        with_labels: bool,
    ) -> Result<ScanPrediction> {
        let mut st = InferStages::default();
        let mut t = Instant::now();
        let raw = read_raw(scan, with_labels)?;
        st.read_s = lap_seconds(&mut t);
        let sample = range_sample(&raw, cfg, None, (scan.sequence, scan.frame))?;
        st.prepare_s = lap_seconds(&mut t);
        let out = forward_pixels(self, &sample)?;
        st.forward_s = lap_seconds(&mut t);
        let px = fuse_pixels(&sample, &out)?;
        st.fusion_s = lap_seconds(&mut t);
        let points = pixels_to_points(&sample, &px, Some(&KnnConfig::default()))?;
        st.to_points_s = lap_seconds(&mut t);
        let clusters = distinct_nonzero(px.instance.iter().copied());
        let objects = distinct_nonzero(targets_of_labels(&sample.labels).1);
        Ok(ScanPrediction { raw, points, clusters, objects, stages: st })
    }

    fn calibration_updates(
        &self,
        scan: &ScanRef,
        cfg: &TrainConfig,
        _stats: &DatasetStats,
    ) -> Result<BufferUpdates<f32>> {
        let raw = read_raw(scan, false)?;
        let sample = range_sample(&raw, cfg, None, (scan.sequence, scan.frame))?;
        let _g = no_grad();
        // Dropout off (no seed): the statistics of the network as evaluated.
        let out = self.forward(None, &sample.image.input, Mode::Train, None);
        Ok(out.with_context(|| format!("batch-norm recalibration on {}", scan.velodyne.display()))?.buffer_updates)
    }

    fn bn_momentum(&self) -> f64 {
        self.config().bn_momentum
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::RawScan;
    use crate::range::predict::predict_points;
    use crate::state::TrainState;
    use crate::step::train_step;

    /// Statistics with every class weighted 1.
    fn unit_stats() -> DatasetStats {
        DatasetStats::uniform(Vec::new(), 1.0)
    }

    #[test]
    fn a_small_panoster_s_learns_a_scan_and_predicts_every_point() {
        let mut cfg = TrainConfig::preset("tiny-s").unwrap();
        cfg.model.salsanext_mut().unwrap().base_channels = 4;
        let s = cfg.model.salsanext_mut().unwrap();
        (s.height, s.width) = (16, 128);
        cfg.optim.lr = 0.05;
        let (scan, labels) = sim::simulate_scan(1, &Default::default());
        let raw = RawScan { xyz: scan.xyz, remission: scan.remission, labels };
        let sample = range_sample(&raw, &cfg, None, (0, 1)).unwrap();
        assert!(sample.valid.len() > 1000 && sample.train_ids.len() == sample.valid.len());
        let mut state = TrainState::<PanosterS<f32>>::new(&cfg).unwrap();
        let stats = unit_stats();
        let losses: Vec<f64> = (0..12).map(|_| train_step(&mut state, &sample, &cfg, &stats).unwrap().loss).collect();
        assert_eq!(state.step, 12);
        assert!(losses[11] < 0.9 * losses[0], "loss {losses:?}");
        for knn in [None, Some(&KnnConfig::default())] {
            let p = predict_points(&state.model, &sample, knn).unwrap();
            assert_eq!((p.semantic.len(), p.instance.len()), (raw.xyz.len(), raw.xyz.len()));
            assert!(p.semantic.iter().all(|&c| c <= 19));
            assert!(p.semantic.iter().zip(&p.instance).all(|(&c, &i)| i == 0 || model::loss::is_thing(c as u32)));
        }
    }
}

//! Validation during training: whole validation scans predicted (no tape, evaluation mode), carried to
//! every raw point, and scored with the official panoptic metric of the `eval` crate.

use crate::config::TrainConfig;
use crate::data::loader::eval_sample;
use crate::data::DatasetStats;
use crate::metrics::ValidRecord;
use crate::predict::{predict_layer0, to_raw_points};
use eval::kitti::{prediction_labels, ScanRef};
use eval::panoptic::{PanopticEval, Scores};
use indicatif::{ProgressBar, ProgressStyle};
use model::PanosterK;
use std::time::Instant;

/// Scores `model` on `scans` (their labels must exist); shows a bar when `progress`.
pub fn validate(
    model: &PanosterK<f32>,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    scans: &[ScanRef],
    progress: bool,
) -> Result<(Scores, f64), String> {
    let start = Instant::now();
    let pyramid = cfg.model.pyramid_config(stats.neighbor_limits.clone());
    let bar = if progress { ProgressBar::new(scans.len() as u64) } else { ProgressBar::hidden() };
    if let Ok(style) = ProgressStyle::with_template("  validating [{bar:24}] {pos}/{len} scans  {per_sec}") {
        bar.set_style(style.progress_chars("=> "));
    }
    let mut acc = PanopticEval::new(cfg.run.min_points);
    for s in scans {
        let (sample, raw) = eval_sample(s, cfg, &pyramid, true)?;
        let layer0 = predict_layer0(model, &sample)?;
        let pred = to_raw_points(&sample.sensor_points, &layer0, &raw.xyz)?;
        let labels = prediction_labels(&pred.semantic, &pred.instance)?;
        acc.add_scan(&raw.labels, &labels).map_err(|e| format!("{}: {e}", s.labels.display()))?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((acc.summary(), start.elapsed().as_secs_f64()))
}

/// The log record of a validation.
pub fn record(step: u64, s: &Scores, seconds: f64) -> ValidRecord {
    ValidRecord {
        step,
        scans: s.scans,
        pq: s.pq,
        pq_dagger: s.pq_dagger,
        pq_th: s.pq_th,
        rq_th: s.rq_th,
        pq_st: s.pq_st,
        sq: s.sq,
        rq: s.rq,
        miou: s.miou,
        seconds,
    }
}

/// Up to `n` scans spread evenly over `scans` (all when `n` is 0 or too large).
pub fn spread(scans: &[ScanRef], n: usize) -> Vec<ScanRef> {
    if n == 0 || n >= scans.len() {
        return scans.to_vec();
    }
    (0..n).map(|i| scans[i * scans.len() / n].clone()).collect()
}

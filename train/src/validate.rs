//! Validation during training: whole validation scans predicted (no tape, evaluation mode), carried to
//! every raw point, and scored with the official panoptic metric of the `eval` crate, both as the network
//! predicts them and after the paper's post-processing (`eval::post` with its defaults, as `infer --post`),
//! so that the log shows what the instance branch does on its own.

use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::error::{Context, Result};
use crate::infer::scans_in_flight;
use crate::metrics::ValidRecord;
use crate::network::TrainNetwork;
use eval::panoptic::{PanopticEval, Scores, THINGS_ORDER};
use eval::post::PostConfig;
use kitti::{prediction_labels, ScanRef};
use progress::Progress;
use rayon::prelude::*;
use std::time::Instant;

/// Training id of `car`.
const CAR: u8 = 1;

/// What one validation measured.
#[derive(Clone, Debug)]
pub(crate) struct Validation {
    /// Scores of the network's own predictions (the run's metric, `best.safetensors` follows its PQ).
    pub(crate) scores: Scores,
    /// Scores after the post-processing.
    pub(crate) post: Scores,
    /// Mean over scans of the distinct instance ids on the network's own points (PanosterK's layer-0
    /// points, PanosterS's pixels) predicted as things.
    pub(crate) clusters_per_scan: f64,
    /// Mean over scans of the ground-truth thing objects among the network's own points.
    pub(crate) objects_per_scan: f64,
    /// Seconds the validation took.
    pub(crate) seconds: f64,
}

/// Scores `model` on `scans` (their labels must exist); shows its progress when `progress`.
pub(crate) fn validate<M: TrainNetwork>(
    model: &M,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    scans: &[ScanRef],
    progress: bool,
) -> Result<Validation> {
    let start = Instant::now();
    let bar = Progress::new("  validating", "scans", scans.len() as u64, progress);
    let post_cfg = PostConfig::default();
    let mut acc = PanopticEval::new(cfg.run.min_points);
    let mut acc_post = PanopticEval::new(cfg.run.min_points);
    let (mut clusters, mut objects) = (0usize, 0usize);
    // Scans predicted in parallel windows, scored in scan order: the same sums at any thread count.
    for window in scans.chunks(scans_in_flight()) {
        let done: Vec<Result<Scored>> =
            window.par_iter().map(|s| predict_and_post(model, s, cfg, stats, &post_cfg)).collect();
        for (s, d) in window.iter().zip(done) {
            let d = d?;
            clusters += d.clusters;
            objects += d.objects;
            acc.add_scan(&d.truth, &d.labels).with_context(|| s.labels.display().to_string())?;
            acc_post.add_scan(&d.truth, &d.post_labels).with_context(|| s.labels.display().to_string())?;
            bar.inc();
        }
    }
    bar.finish();
    let per_scan = |n: usize| n as f64 / scans.len().max(1) as f64;
    Ok(Validation {
        scores: acc.summary(),
        post: acc_post.summary(),
        clusters_per_scan: per_scan(clusters),
        objects_per_scan: per_scan(objects),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// One validation scan's labels, as predicted and after the post-processing, beside its ground truth.
struct Scored {
    truth: Vec<u32>,
    labels: Vec<u32>,
    post_labels: Vec<u32>,
    clusters: usize,
    objects: usize,
}

/// Predicts `s` and post-processes a copy of the prediction.
fn predict_and_post<M: TrainNetwork>(
    model: &M,
    s: &ScanRef,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    post_cfg: &PostConfig,
) -> Result<Scored> {
    let p = model.predict_scan(s, cfg, stats, true)?;
    let (raw, mut pred) = (p.raw, p.points);
    let labels = prediction_labels(&pred.semantic, &pred.instance)?;
    eval::post::apply(post_cfg, &raw.xyz, &mut pred.semantic, &mut pred.instance)
        .with_context(|| s.velodyne.display().to_string())?;
    let post_labels = prediction_labels(&pred.semantic, &pred.instance)?;
    Ok(Scored { truth: raw.labels, labels, post_labels, clusters: p.clusters, objects: p.objects })
}

/// Thing true positives, false positives and false negatives summed over the 8 thing classes.
pub(crate) fn thing_counts(s: &Scores) -> [u64; 3] {
    THINGS_ORDER.iter().filter_map(|&c| s.class(c)).fold([0; 3], |a, c| [a[0] + c.tp, a[1] + c.fp, a[2] + c.fn_])
}

/// RQ of the car class (0 when absent).
pub(crate) fn car_rq(s: &Scores) -> f64 {
    s.class(CAR).map_or(0.0, |c| c.rq)
}

/// The log record of a validation.
pub(crate) fn record(step: u64, v: &Validation) -> ValidRecord {
    let [post_tp, post_fp, post_fn] = thing_counts(&v.post);
    ValidRecord {
        clusters_per_scan: v.clusters_per_scan,
        objects_per_scan: v.objects_per_scan,
        post_pq: v.post.pq,
        post_pq_th: v.post.pq_th,
        post_rq_th: v.post.rq_th,
        post_car_rq: car_rq(&v.post),
        post_thing_tp: post_tp,
        post_thing_fp: post_fp,
        post_thing_fn: post_fn,
        ..record_scores(step, &v.scores, v.seconds)
    }
}

/// The log record of scores alone (no post-processed scores or cluster counts: those fields stay 0).
fn record_scores(step: u64, s: &Scores, seconds: f64) -> ValidRecord {
    let [tp, fp, fn_] = thing_counts(s);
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
        car_rq: car_rq(s),
        thing_tp: tp,
        thing_fp: fp,
        thing_fn: fn_,
        clusters_per_scan: 0.0,
        objects_per_scan: 0.0,
        post_pq: 0.0,
        post_pq_th: 0.0,
        post_rq_th: 0.0,
        post_car_rq: 0.0,
        post_thing_tp: 0,
        post_thing_fp: 0,
        post_thing_fn: 0,
    }
}

/// Up to `n` scans spread evenly over `scans` (all when `n` is 0 or too large).
pub(crate) fn spread(scans: &[ScanRef], n: usize) -> Vec<ScanRef> {
    if n == 0 || n >= scans.len() {
        return scans.to_vec();
    }
    (0..n).map(|i| scans[i * scans.len() / n].clone()).collect()
}

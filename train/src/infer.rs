//! `panoster infer`: panoptic predictions for whole scans, written in the official layout
//! (`PRED/sequences/SS/predictions/NNNNNN.label`, raw ids, instance in the high 16 bits, 0 on stuff) so
//! that `panoster eval` and the official SemanticKITTI scorer read them; optional post-processing.

use crate::checkpoint;
use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::error::{Context, Result};
use crate::infer_stages::{lap_seconds, InferStages};
use crate::network::{with_network, NetworkJob, TrainNetwork};
use crate::state::{config_of, load_for_inference};
use eval::post::{PostConfig, PostStats};
use kitti::{list_scans, parse_split, prediction_labels, write_labels, ScanRef};
use progress::Progress;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// What to predict.
#[derive(Clone, Debug)]
pub struct InferOptions {
    /// A training checkpoint (`last.safetensors` or `best.safetensors`).
    pub checkpoint: PathBuf,
    /// Dataset root (SemanticKITTI layout).
    pub data: PathBuf,
    /// Split or sequences (`valid`, `train`, `test`, `08,09`).
    pub split: String,
    /// Predictions root.
    pub out: PathBuf,
    /// Run the paper's post-processing (post_cyclists, post_splitter, post_merger with their defaults).
    pub post: bool,
    /// Show the progress (a bar on a terminal, else lines).
    pub progress: bool,
}

/// What a run of `infer` did.
#[derive(Clone, Debug, Default)]
pub struct InferOutcome {
    /// Scans predicted.
    pub scans: usize,
    /// Of them, scans without a point (a 0-byte `.bin`): each got an empty prediction file.
    pub empty: usize,
    /// Raw points labelled.
    pub points: u64,
    /// Seconds spent on the scans (reading, forward, writing), model loading excluded.
    pub seconds: f64,
    /// Seconds of each stage, summed over the scans with points.
    pub stages: InferStages,
    /// What the post-processing changed, summed over scans.
    pub post: PostStats,
}

impl InferOutcome {
    /// Scans per second, everything included.
    pub fn scans_per_second(&self) -> f64 {
        self.scans as f64 / self.seconds.max(1e-9)
    }
}

/// Runs `panoster infer` with the network the checkpoint holds (PanosterK or PanosterS).
pub fn run(opts: &InferOptions) -> Result<InferOutcome> {
    run_loaded(checkpoint::load(&opts.checkpoint)?, opts)
}

/// As [`run`], with the checkpoint already in memory (`opts.checkpoint` names it in messages).
pub fn run_loaded(c: checkpoint::Checkpoint, opts: &InferOptions) -> Result<InferOutcome> {
    let arch = config_of(&c, &opts.checkpoint)?.model.arch();
    with_network(arch, Infer { checkpoint: c, opts })
}

/// Inference with the network the checkpoint's config names.
struct Infer<'a> {
    checkpoint: checkpoint::Checkpoint,
    opts: &'a InferOptions,
}

impl NetworkJob for Infer<'_> {
    type Output = Result<InferOutcome>;
    fn run<M: TrainNetwork>(self) -> Result<InferOutcome> {
        run_with::<M>(self.checkpoint, self.opts)
    }
}

fn run_with<M: TrainNetwork>(c: checkpoint::Checkpoint, opts: &InferOptions) -> Result<InferOutcome> {
    let (model, cfg, stats, step) = load_for_inference::<M>(c, &opts.checkpoint)?;
    let sequences = parse_split(&opts.split)?;
    let scans = list_scans(&opts.data, &sequences)?;
    if opts.progress {
        println!(
            "predicting {} scans of '{}' with {} ({}, preset '{}', step {step}){}",
            scans.len(),
            opts.split,
            opts.checkpoint.display(),
            M::NAME,
            cfg.preset,
            if opts.post { ", with post-processing" } else { "" }
        );
    }
    let post = PostConfig::default();
    let bar = Progress::new("infer", "scans", scans.len() as u64, opts.progress);
    let start = Instant::now();
    let mut out = InferOutcome::default();
    for window in scans.chunks(scans_in_flight()) {
        let done: Vec<Result<ScanDone>> =
            window.par_iter().map(|s| infer_scan(&model, s, &cfg, &stats, &post, opts)).collect();
        // In scan order, so the first failing scan is the one reported at any thread count.
        for (s, d) in window.iter().zip(done) {
            let d = d?;
            if d.empty {
                bar.println(format!(
                    "note: {}: no points (0-byte scan): wrote an empty prediction {}",
                    s.velodyne.display(),
                    s.prediction(&opts.out).display()
                ));
                out.empty += 1;
            }
            out.scans += 1;
            out.points += d.points;
            out.stages.add(&d.stages);
            out.post.cyclists_relabelled += d.post.cyclists_relabelled;
            out.post.instances_split_off += d.post.instances_split_off;
            out.post.instances_merged += d.post.instances_merged;
            bar.inc();
        }
    }
    bar.finish();
    out.seconds = start.elapsed().as_secs_f64();
    Ok(out)
}

/// Scans predicted at once (by `infer` and the validation): two where there are two threads. On 2 cores
/// two scans, each on its own core, ran 1.6x the scans per second of one scan at a time split over both
/// (its small ops lose much of the second core to hand-offs); more would multiply the memory for little
/// more overlap.
pub(crate) fn scans_in_flight() -> usize {
    rayon::current_num_threads().clamp(1, 2)
}

/// What predicting one scan did.
struct ScanDone {
    /// The scan had no point (an empty prediction file was written).
    empty: bool,
    /// Raw points labelled.
    points: u64,
    /// Seconds of each stage.
    stages: InferStages,
    /// What the post-processing changed.
    post: PostStats,
}

/// Predicts scan `s`, post-processes it when asked, and writes its prediction file.
fn infer_scan<M: TrainNetwork>(
    model: &M,
    s: &ScanRef,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    post: &PostConfig,
    opts: &InferOptions,
) -> Result<ScanDone> {
    if s.has_no_points()? {
        write_labels(s.prediction(&opts.out), &[])?;
        return Ok(ScanDone { empty: true, points: 0, stages: InferStages::default(), post: PostStats::default() });
    }
    let p = model.predict_scan(s, cfg, stats, false)?;
    let mut stages = p.stages;
    let mut t = Instant::now();
    let (raw, mut pred) = (p.raw, p.points);
    let mut post_stats = PostStats::default();
    if opts.post {
        post_stats = eval::post::apply(post, &raw.xyz, &mut pred.semantic, &mut pred.instance)
            .with_context(|| s.velodyne.display().to_string())?;
    }
    stages.post_s = lap_seconds(&mut t);
    let labels = prediction_labels(&pred.semantic, &pred.instance)?;
    write_labels(s.prediction(&opts.out), &labels)?;
    stages.write_s = lap_seconds(&mut t);
    Ok(ScanDone { empty: false, points: labels.len() as u64, stages, post: post_stats })
}

//! A PanosterS training run (what `panoster train` does when `model.arch = "salsanext"`): class weights
//! from the training labels, the step loop over range-image samples (scan order and augmentation a
//! function of (seed, step), as for PanosterK), a checkpoint, and the final validation with and without
//! the kNN back-projection, written to `scores.json`.

use super::predict::predict_points;
use super::sample::range_sample;
use super::step::{range_train_step, RangeState};
use crate::checkpoint::{self, Checkpoint};
use crate::config::TrainConfig;
use crate::data::sample::{targets_of_labels, DataRng};
use crate::data::{read_raw, scan_for_step, step_seed};
use crate::metrics::{MetricsLog, Record};
use crate::range_knn::KnnConfig;
use crate::step::StepError;
use crate::validate::record_scores;
use eval::kitti::{prediction_labels, write_atomic, ScanRef};
use eval::panoptic::{PanopticEval, Scores};
use rand::SeedableRng;
use std::path::Path;
use std::time::Instant;

/// `format` metadata of a PanosterS checkpoint.
pub const FORMAT_S: &str = "panoster-train-s-v1";

/// The 19 class weights of `scans` (SemanticKITTI's inverse-frequency rule of `model::loss`).
pub fn class_weights(scans: &[ScanRef]) -> Result<Vec<f64>, String> {
    let mut counts = vec![0u64; model::loss::NUM_CLASSES];
    for s in scans {
        let raw = read_raw(s, true)?;
        for t in targets_of_labels(&raw.labels).0 {
            if t > 0 {
                counts[t as usize - 1] += 1;
            }
        }
    }
    model::loss::class_weights_from_counts(&counts).map_err(|e| e.to_string())
}

/// Validation scores of `state` on `scans`: with the kNN back-projection, and without it.
pub fn validate_s(state: &RangeState, cfg: &TrainConfig, scans: &[ScanRef]) -> Result<(Scores, Scores), String> {
    let mut with = PanopticEval::new(cfg.run.min_points);
    let mut without = PanopticEval::new(cfg.run.min_points);
    let knn = KnnConfig::default();
    for s in scans {
        let raw = read_raw(s, true)?;
        let sample = range_sample(&raw, cfg, None, (s.sequence, s.frame))?;
        for (acc, k) in [(&mut with, Some(&knn)), (&mut without, None)] {
            let p = predict_points(&state.model, &sample, k)?;
            let labels = prediction_labels(&p.semantic, &p.instance)?;
            acc.add_scan(&raw.labels, &labels).map_err(|e| format!("{}: {e}", s.labels.display()))?;
        }
    }
    Ok((with.summary(), without.summary()))
}

/// The checkpoint of a PanosterS state.
fn save(state: &RangeState, cfg: &TrainConfig, path: &Path, scores: Option<&Scores>) -> Result<(), String> {
    let mut c = Checkpoint::default();
    for (name, t) in state.model.params().named_tensors() {
        c.tensors.insert(name.to_string(), t.clone());
    }
    c.metadata.insert("format".into(), FORMAT_S.into());
    c.metadata.insert("step".into(), state.step.to_string());
    c.metadata.insert("config".into(), cfg.to_toml()?);
    c.metadata.insert("parameters".into(), state.model.num_parameters().to_string());
    if let Some(s) = scores {
        c.metadata.insert("scores".into(), s.to_json().to_string());
    }
    checkpoint::save(path, &c)
}

/// Trains PanosterS in `run_dir` and returns the final validation (with kNN).
pub fn train_s(
    cfg: &TrainConfig,
    run_dir: &Path,
    train_scans: &[ScanRef],
    valid_scans: &[ScanRef],
    init_from: Option<&Path>,
) -> Result<Scores, String> {
    if train_scans.is_empty() || valid_scans.is_empty() {
        return Err("PanosterS needs labelled training and validation scans".into());
    }
    let weights = class_weights(train_scans)?;
    let mut state = RangeState::new(cfg)?;
    if let Some(p) = init_from {
        crate::state::init_weights_from(p, state.model.params_mut())?;
        println!("network weights from {}", p.display());
    }
    println!(
        "PanosterS preset '{}': {} parameters, {} x {} range image; {} steps, lr {}",
        cfg.preset,
        state.model.num_parameters(),
        cfg.salsanext.height,
        cfg.salsanext.width,
        cfg.run.steps,
        cfg.optim.lr
    );
    let mut log = MetricsLog::open(run_dir, None)?;
    let started = Instant::now();
    let every = (cfg.run.steps / 20).max(1);
    while state.step < cfg.run.steps {
        let scan = &train_scans[scan_for_step(cfg.run.seed, state.step, train_scans.len())];
        let raw = read_raw(scan, true)?;
        let mut rng = DataRng::seed_from_u64(step_seed(cfg.run.seed, state.step));
        let sample = range_sample(&raw, cfg, Some(&mut rng), (scan.sequence, scan.frame))?;
        let rec = range_train_step(&mut state, &sample, cfg, &weights).map_err(|e| match e {
            StepError::NonFinite(m) => format!("{m}. Try a lower optim.lr."),
            StepError::Other(m) => m,
        })?;
        log.append(&Record::Train(rec.clone()))?;
        if rec.step % every == 0 || rec.step == 1 {
            let per = started.elapsed().as_secs_f64() / rec.step as f64;
            println!(
                "step {}/{}: {} {:.2} s/step ETA {:.0} s",
                rec.step,
                cfg.run.steps,
                rec.loss_summary(),
                per,
                per * (cfg.run.steps - rec.step) as f64
            );
        }
    }
    let t = Instant::now();
    let (with, without) = validate_s(&state, cfg, valid_scans)?;
    let secs = t.elapsed().as_secs_f64();
    for (name, s) in [("kNN", &with), ("own pixel", &without)] {
        println!(
            "step {}: validation ({name}) PQ {:.3}  RQ_th {:.3}  SQ {:.3}  mIoU {:.3}  ({} scans)",
            state.step, s.pq, s.rq_th, s.sq, s.miou, s.scans
        );
    }
    log.append(&Record::Valid(record_scores(state.step, &with, secs)))?;
    save(&state, cfg, &run_dir.join(crate::state::LAST), Some(&with))?;
    let json = serde_json::json!({"knn": with.to_json(), "without_knn": without.to_json()});
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    write_atomic(run_dir.join("scores.json"), text.as_bytes()).map_err(|e| e.to_string())?;
    Ok(with)
}

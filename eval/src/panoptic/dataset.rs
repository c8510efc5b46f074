//! Scoring a whole dataset split: pairing gt and prediction files by name, reading and scoring them in
//! parallel, and accumulating in sorted scan order so that the result does not depend on the threads.

use super::accumulator::PanopticEval;
use crate::kitti::{read_labels, sequence_dir};
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// One scan to score: its ground-truth labels, its predictions and (if present) its point cloud.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScanPair {
    /// `DATASET/sequences/SS/labels/NNNNNN.label`.
    pub gt: PathBuf,
    /// `PRED/sequences/SS/predictions/NNNNNN.label`.
    pub pred: PathBuf,
    /// `DATASET/sequences/SS/velodyne/NNNNNN.bin`, used only to check the point count when it exists.
    pub velodyne: PathBuf,
}

fn label_names(dir: &Path) -> Result<BTreeSet<String>, String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: cannot list: {e}", dir.display()))?;
    let mut names = BTreeSet::new();
    for entry in entries {
        let entry = entry.map_err(|e| format!("{}: cannot list: {e}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".label") && !name.starts_with('.') {
            names.insert(name);
        }
    }
    Ok(names)
}

/// Pairs `labels/*.label` with `predictions/*.label` by file name for each sequence, sorted by sequence then
/// name. Predictions are under `predictions` or, when it is `None`, beside `labels/` in the dataset (the
/// official layout). A file without its partner is an error naming both paths.
pub fn pair_files(dataset: &Path, predictions: Option<&Path>, sequences: &[u32]) -> Result<Vec<ScanPair>, String> {
    let pred_root = predictions.unwrap_or(dataset);
    let mut pairs = Vec::new();
    for &seq in sequences {
        let gt_dir = sequence_dir(dataset, seq).join("labels");
        let pred_dir = sequence_dir(pred_root, seq).join("predictions");
        let vel_dir = sequence_dir(dataset, seq).join("velodyne");
        if !gt_dir.is_dir() {
            return Err(format!(
                "{}: no ground-truth folder for sequence {seq:02} (expected DATASET/sequences/SS/labels)",
                gt_dir.display()
            ));
        }
        if !pred_dir.is_dir() {
            return Err(format!(
                "{}: no prediction folder for sequence {seq:02}, whose ground truth is in {}",
                pred_dir.display(),
                gt_dir.display()
            ));
        }
        let gt_names = label_names(&gt_dir)?;
        let pred_names = label_names(&pred_dir)?;
        if let Some(name) = gt_names.difference(&pred_names).next() {
            let n = gt_names.difference(&pred_names).count();
            return Err(format!(
                "{}: missing prediction for ground truth {} ({n} ground-truth file(s) of sequence {seq:02} have none)",
                pred_dir.join(name).display(),
                gt_dir.join(name).display()
            ));
        }
        if let Some(name) = pred_names.difference(&gt_names).next() {
            let n = pred_names.difference(&gt_names).count();
            return Err(format!(
                "{}: prediction without ground truth {} ({n} prediction file(s) of sequence {seq:02} have none)",
                pred_dir.join(name).display(),
                gt_dir.join(name).display()
            ));
        }
        for name in gt_names {
            let stem = name.trim_end_matches(".label");
            pairs.push(ScanPair {
                gt: gt_dir.join(&name),
                pred: pred_dir.join(&name),
                velodyne: vel_dir.join(format!("{stem}.bin")),
            });
        }
    }
    Ok(pairs)
}

/// Reads and scores one pair on its own accumulator; errors name both files.
pub fn score_pair(pair: &ScanPair, min_points: u32) -> Result<PanopticEval, String> {
    let gt = read_labels(&pair.gt, None).map_err(|e| e.to_string())?;
    let pred = read_labels(&pair.pred, None).map_err(|e| e.to_string())?;
    if gt.len() != pred.len() {
        return Err(format!(
            "{}: has {} labels but its ground truth {} has {}",
            pair.pred.display(),
            pred.len(),
            pair.gt.display(),
            gt.len()
        ));
    }
    if let Ok(meta) = std::fs::metadata(&pair.velodyne) {
        let bytes = meta.len();
        if !bytes.is_multiple_of(16) || bytes / 16 != gt.len() as u64 {
            return Err(format!(
                "{}: has {} labels but its scan {} has {} bytes ({} points of 16 bytes)",
                pair.gt.display(),
                gt.len(),
                pair.velodyne.display(),
                bytes,
                bytes as f64 / 16.0
            ));
        }
    }
    let mut eval = PanopticEval::new(min_points);
    eval.add_scan(&gt, &pred).map_err(|e| format!("{} vs {}: {e}", pair.gt.display(), pair.pred.display()))?;
    Ok(eval)
}

/// Scores all pairs in parallel (rayon) and merges the per-scan counts in the given order, so that the
/// result is the same for any number of threads. `progress` is called once per finished scan.
/// The first failing scan (in order) gives the error.
pub fn evaluate_pairs(
    pairs: &[ScanPair],
    min_points: u32,
    progress: &(dyn Fn() + Sync),
) -> Result<PanopticEval, String> {
    // Chunks bound the memory of the per-scan results; within a chunk scans run in parallel.
    const CHUNK: usize = 1024;
    let mut total = PanopticEval::new(min_points);
    for chunk in pairs.chunks(CHUNK) {
        let results: Vec<Result<PanopticEval, String>> = chunk
            .par_iter()
            .map(|p| {
                let r = score_pair(p, min_points);
                progress();
                r
            })
            .collect();
        for r in results {
            total.merge(&r?)?;
        }
    }
    Ok(total)
}

/// Pairs and scores a split of a dataset (see [`pair_files`] and [`evaluate_pairs`]).
pub fn evaluate_dataset(
    dataset: &Path,
    predictions: Option<&Path>,
    sequences: &[u32],
    min_points: u32,
    progress: &(dyn Fn() + Sync),
) -> Result<PanopticEval, String> {
    let pairs = pair_files(dataset, predictions, sequences)?;
    if pairs.is_empty() {
        return Err(format!("{}: no label files in sequences {:?}", dataset.display(), sequences));
    }
    evaluate_pairs(&pairs, min_points, progress)
}

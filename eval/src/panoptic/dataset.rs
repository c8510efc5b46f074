//! Scoring a whole dataset split: pairing gt and prediction files by name, reading and scoring them in
//! parallel, and accumulating in sorted scan order so that the result does not depend on the threads.

use super::accumulator::PanopticEval;
use crate::{EvalError, Result};
use kitti::{read_labels, sequence_dir, FileError};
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

fn label_names(dir: &Path) -> Result<BTreeSet<String>> {
    let entries = std::fs::read_dir(dir).map_err(|e| FileError::new(dir, format!("cannot list: {e}")))?;
    let mut names = BTreeSet::new();
    for entry in entries {
        let entry = entry.map_err(|e| FileError::new(dir, format!("cannot list: {e}")))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".label") && !name.starts_with('.') {
            names.insert(name);
        }
    }
    Ok(names)
}

/// The scans of a split that can be scored, and the predictions that were left out because their scan has no
/// labels.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Pairing {
    /// Ground truth and prediction side by side, sorted by sequence then name.
    pub pairs: Vec<ScanPair>,
    /// Predictions of scans that exist (`velodyne/NNNNNN.bin`) but have no labels, as `panoster infer` writes
    /// for the unlabeled scans of a split: not scored, reported by the caller.
    pub unlabeled: Vec<PathBuf>,
}

/// Pairs `labels/*.label` with `predictions/*.label` by file name for each sequence, sorted by sequence then
/// name. Predictions are under `predictions` or, when it is `None`, beside `labels/` in the dataset (the
/// official layout). A prediction of an unlabeled scan (its `velodyne/` file is there, its label is not) is
/// listed in [`Pairing::unlabeled`]; any other file without its partner is an error naming both paths.
pub fn pair_files(dataset: &Path, predictions: Option<&Path>, sequences: &[u32]) -> Result<Pairing> {
    let pred_root = predictions.unwrap_or(dataset);
    let mut pairs = Vec::new();
    let mut unlabeled = Vec::new();
    for &seq in sequences {
        let gt_dir = sequence_dir(dataset, seq).join("labels");
        let pred_dir = sequence_dir(pred_root, seq).join("predictions");
        let vel_dir = sequence_dir(dataset, seq).join("velodyne");
        if !gt_dir.is_dir() {
            return Err(EvalError::dataset(
                &gt_dir,
                format!("no ground-truth folder for sequence {seq:02} (expected DATASET/sequences/SS/labels)"),
            ));
        }
        if !pred_dir.is_dir() {
            return Err(EvalError::dataset(
                &pred_dir,
                format!("no prediction folder for sequence {seq:02}, whose ground truth is in {}", gt_dir.display()),
            ));
        }
        let gt_names = label_names(&gt_dir)?;
        let pred_names = label_names(&pred_dir)?;
        if let Some(name) = gt_names.difference(&pred_names).next() {
            let n = gt_names.difference(&pred_names).count();
            return Err(EvalError::dataset(
                pred_dir.join(name),
                format!(
                    "missing prediction for ground truth {} ({n} ground-truth file(s) of sequence {seq:02} have none)",
                    gt_dir.join(name).display()
                ),
            ));
        }
        let (skipped, stray): (Vec<&String>, Vec<&String>) = pred_names
            .difference(&gt_names)
            .partition(|name| vel_dir.join(format!("{}.bin", name.trim_end_matches(".label"))).is_file());
        unlabeled.extend(skipped.into_iter().map(|name| pred_dir.join(name)));
        if let Some(name) = stray.first() {
            let n = stray.len();
            return Err(EvalError::dataset(
                pred_dir.join(name),
                format!(
                    "prediction without ground truth {} or scan {} ({n} prediction file(s) of sequence {seq:02} \
                     have neither)",
                    gt_dir.join(name).display(),
                    vel_dir.join(name.trim_end_matches(".label")).with_extension("bin").display()
                ),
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
    Ok(Pairing { pairs, unlabeled })
}

/// Reads and scores one pair on its own accumulator; errors name both files.
pub(crate) fn score_pair(pair: &ScanPair, min_points: u32) -> Result<PanopticEval> {
    let gt = read_labels(&pair.gt, None)?;
    let pred = read_labels(&pair.pred, None)?;
    if gt.len() != pred.len() {
        return Err(EvalError::dataset(
            &pair.pred,
            format!("has {} labels but its ground truth {} has {}", pred.len(), pair.gt.display(), gt.len()),
        ));
    }
    if let Ok(meta) = std::fs::metadata(&pair.velodyne) {
        let bytes = meta.len();
        if !bytes.is_multiple_of(16) || bytes / 16 != gt.len() as u64 {
            return Err(EvalError::dataset(
                &pair.gt,
                format!(
                    "has {} labels but its scan {} has {} bytes ({} points of 16 bytes)",
                    gt.len(),
                    pair.velodyne.display(),
                    bytes,
                    bytes as f64 / 16.0
                ),
            ));
        }
    }
    let mut eval = PanopticEval::new(min_points);
    eval.add_scan(&gt, &pred).map_err(|e| EvalError::Pair {
        gt: pair.gt.clone(),
        pred: pair.pred.clone(),
        source: Box::new(e),
    })?;
    Ok(eval)
}

/// Scores all pairs in parallel (rayon) and merges the per-scan counts in the given order, so that the
/// result is the same for any number of threads. `progress` is called once per finished scan.
/// The first failing scan (in order) gives the error.
pub fn evaluate_pairs(pairs: &[ScanPair], min_points: u32, progress: &(dyn Fn() + Sync)) -> Result<PanopticEval> {
    // Chunks bound the memory of the per-scan results; within a chunk scans run in parallel.
    const CHUNK: usize = 1024;
    let mut total = PanopticEval::new(min_points);
    for chunk in pairs.chunks(CHUNK) {
        let results: Vec<Result<PanopticEval>> = chunk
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
) -> Result<PanopticEval> {
    let pairs = pair_files(dataset, predictions, sequences)?.pairs;
    if pairs.is_empty() {
        return Err(EvalError::dataset(dataset, format!("no label files in sequences {sequences:?}")));
    }
    evaluate_pairs(&pairs, min_points, progress)
}

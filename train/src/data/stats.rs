//! Dataset statistics computed once per run and cached in the run folder: what each network's loss and
//! geometry need of its training data (the class frequencies the cross-entropy weights come from, inverse
//! square root, mean 1, docs/decisions.md item 3; PanosterK's neighbour limits), computed by the network
//! ([`TrainNetwork::dataset_stats`]) and recomputed when their key changes.

use crate::config::TrainConfig;
use crate::error::{Result, TrainError};
use crate::network::TrainNetwork;
use kitti::ScanRef;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File name of the cache in the run folder.
pub(crate) const STATS_FILE: &str = "dataset_stats.json";

/// What the run needs to know about its training data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// What the statistics were computed from (data root, split and preprocessing); a mismatch recomputes.
    pub key: String,
    /// Neighbour limit H_l of each layer.
    pub neighbor_limits: Vec<usize>,
    /// Training points (PanosterK: subsampled; PanosterS: valid pixels) per class 1..=19 (index c-1).
    pub class_counts: Vec<u64>,
    /// Cross-entropy weight of each class 1..=19.
    pub class_weights: Vec<f64>,
    /// Training scans counted.
    pub scans: usize,
    /// Mean points the loss sees per training scan ([`TrainNetwork::POINTS_PER_SCAN`]).
    pub mean_points: f64,
    /// Labelled points with a raw id outside the SemanticKITTI table (trained as ignored).
    pub unknown_ids: u64,
    /// PanosterK: the points of each layer per point of layer 0, over the calibration scans (what the
    /// memory estimate counts the encoder at); empty for PanosterS and in statistics saved before it.
    #[serde(default)]
    pub layer_shares: Vec<f64>,
}

impl DatasetStats {
    /// Statistics of one scan of `mean_points` points with every class counted once and weighted 1, for
    /// benches and tests that step a single prepared sample.
    pub fn uniform(neighbor_limits: Vec<usize>, mean_points: f64) -> Self {
        DatasetStats {
            key: String::new(),
            neighbor_limits,
            class_counts: vec![1; model::loss::NUM_CLASSES],
            class_weights: vec![1.0; model::loss::NUM_CLASSES],
            scans: 1,
            mean_points,
            unknown_ids: 0,
            layer_shares: Vec::new(),
        }
    }
}

/// The statistics cached in `run_dir` when their key matches, else computed and cached (atomically).
/// Returns them and whether they were computed now.
pub fn load_or_compute<M: TrainNetwork>(
    run_dir: &Path,
    root: &Path,
    scans: &[ScanRef],
    cfg: &TrainConfig,
    progress: bool,
) -> Result<(DatasetStats, bool)> {
    let path = run_dir.join(STATS_FILE);
    let key = M::stats_key(root, scans, cfg)?;
    if let Ok(text) = std::fs::read_to_string(&path) {
        let cached: DatasetStats = serde_json::from_str(&text)
            .map_err(|e| TrainError::json(format!("{}: unreadable statistics cache", path.display()), e))?;
        if cached.key == key {
            return Ok((cached, false));
        }
    }
    let stats = M::dataset_stats(root, scans, cfg, progress)?;
    let text = serde_json::to_string_pretty(&stats).map_err(|e| TrainError::json("dataset statistics", e))?;
    kitti::write_atomic(&path, text.as_bytes())?;
    Ok((stats, true))
}

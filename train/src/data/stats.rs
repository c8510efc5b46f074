//! Dataset statistics computed once per run and cached in the run folder: the neighbour limit of each
//! pyramid layer (the calibrated percentile of neighbour counts, docs/decisions.md item 6) and the class
//! frequencies the cross-entropy weights come from (inverse square root, mean 1, docs/decisions.md item 3).

use super::prepare::{cap_points, subsample_scan};
use super::sample::{targets_of_labels, DataRng};
use super::source::read_raw;
use crate::config::TrainConfig;
use crate::error::{Context, Result, TrainError};
use indicatif::{ProgressBar, ProgressStyle};
use kitti::ScanRef;
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File name of the cache in the run folder.
pub const STATS_FILE: &str = "dataset_stats.json";

/// What the run needs to know about its training data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// What the statistics were computed from (data root, split and preprocessing); a mismatch recomputes.
    pub key: String,
    /// Neighbour limit H_l of each layer.
    pub neighbor_limits: Vec<usize>,
    /// Subsampled training points per class 1..=19 (index c-1).
    pub class_counts: Vec<u64>,
    /// Cross-entropy weight of each class 1..=19.
    pub class_weights: Vec<f64>,
    /// Training scans counted.
    pub scans: usize,
    /// Mean layer-0 points per training scan (after the cap).
    pub mean_points: f64,
    /// Labelled points with a raw id outside the SemanticKITTI table (trained as ignored).
    pub unknown_ids: u64,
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
        }
    }
}

/// The key that identifies the statistics of `scans` under `cfg`.
pub fn stats_key(root: &Path, scans: &[ScanRef], cfg: &TrainConfig) -> String {
    let d = &cfg.data;
    let m = &cfg.model;
    if m.arch == model::config::Arch::Salsanext {
        let s = &cfg.salsanext;
        return format!(
            "root={} split={} scans={} arch=salsanext image={}x{}",
            root.display(),
            d.train_split,
            scans.len(),
            s.height,
            s.width
        );
    }
    format!(
        "root={} split={} scans={} crop={} dl={} max_points={} layers={} conv_radius={} percentile={} calibration_scans={}",
        root.display(),
        d.train_split,
        scans.len(),
        d.crop_radius,
        m.first_dl,
        d.max_points,
        m.resnet_blocks.len(),
        m.conv_radius,
        d.neighbor_percentile,
        d.calibration_scans
    )
}

/// Computes the statistics over the training `scans` (PanosterS's: [`crate::range::stats::pixel_stats`]; in parallel over scans; the result does not depend
/// on the thread count). The point cap uses a fixed per-scan seed, so the counts are reproducible.
pub fn compute(root: &Path, scans: &[ScanRef], cfg: &TrainConfig, progress: bool) -> Result<DatasetStats> {
    if cfg.model.arch == model::config::Arch::Salsanext {
        return crate::range::stats::pixel_stats(root, scans, cfg);
    }
    let n = scans.len();
    let calib = cfg.data.calibration_scans;
    let calibrate_on = |i: usize| calib == 0 || calib >= n || (i * calib) / n != ((i + 1) * calib) / n;
    let bar = if progress { ProgressBar::new(n as u64) } else { ProgressBar::hidden() };
    if let Ok(style) = ProgressStyle::with_template("dataset statistics [{bar:32}] {pos}/{len} scans  ETA {eta}") {
        bar.set_style(style.progress_chars("=> "));
    }
    type PerScan = (Vec<u64>, u64, usize, Option<Vec<[f32; 3]>>);
    let per_scan: Vec<Result<PerScan>> = scans
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let raw = read_raw(s, true)?;
            let mut p =
                subsample_scan(&raw, cfg.data.crop_radius, cfg.model.first_dl, &s.velodyne.display().to_string())?;
            cap_points(&mut p, cfg.data.max_points, &mut DataRng::seed_from_u64(i as u64));
            let (train, _, unknown) = targets_of_labels(&p.labels);
            let mut counts = vec![0u64; model::loss::NUM_CLASSES];
            for t in train {
                if t > 0 {
                    counts[t as usize - 1] += 1;
                }
            }
            bar.inc(1);
            let len = p.len();
            Ok((counts, unknown as u64, len, calibrate_on(i).then_some(p.points)))
        })
        .collect();
    bar.finish_and_clear();
    let mut counts = vec![0u64; model::loss::NUM_CLASSES];
    let (mut unknown, mut points) = (0u64, 0usize);
    let mut clouds = Vec::new();
    for r in per_scan {
        let (c, u, len, cloud) = r?;
        counts.iter_mut().zip(c).for_each(|(a, b)| *a += b);
        unknown += u;
        points += len;
        clouds.extend(cloud);
    }
    let pyr = cfg.model.pyramid_config(Vec::new());
    let neighbor_limits = ops::calibrate_neighbor_limits(&clouds, &pyr, cfg.data.neighbor_percentile)
        .context("neighbour-limit calibration")?;
    let class_weights = model::loss::class_weights_from_counts(&counts)
        .with_context(|| format!("{}: class weights of the training split", root.display()))?;
    Ok(DatasetStats {
        key: stats_key(root, scans, cfg),
        neighbor_limits,
        class_counts: counts,
        class_weights,
        scans: n,
        mean_points: points as f64 / n as f64,
        unknown_ids: unknown,
    })
}

/// The statistics cached in `run_dir` when their key matches, else computed and cached (atomically).
/// Returns them and whether they were computed now.
pub fn load_or_compute(
    run_dir: &Path,
    root: &Path,
    scans: &[ScanRef],
    cfg: &TrainConfig,
    progress: bool,
) -> Result<(DatasetStats, bool)> {
    let path = run_dir.join(STATS_FILE);
    let key = stats_key(root, scans, cfg);
    if let Ok(text) = std::fs::read_to_string(&path) {
        let cached: DatasetStats = serde_json::from_str(&text)
            .map_err(|e| TrainError::json(format!("{}: unreadable statistics cache", path.display()), e))?;
        if cached.key == key {
            return Ok((cached, false));
        }
    }
    let stats = compute(root, scans, cfg, progress)?;
    let text = serde_json::to_string_pretty(&stats).map_err(|e| TrainError::json("dataset statistics", e))?;
    kitti::write_atomic(&path, text.as_bytes())?;
    Ok((stats, true))
}

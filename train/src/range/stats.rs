//! PanosterS's dataset statistics: the class frequencies of the pixels its loss sees (the valid pixels of
//! the unaugmented projections), hence its cross-entropy weights by the same rule as PanosterK's; no
//! neighbour limits (a range image has no pyramid).

use super::sample::range_sample;
use crate::config::TrainConfig;
use crate::data::read_raw;
use crate::data::targets_of_labels;
use crate::data::DatasetStats;
use crate::error::{Context, Result};
use kitti::ScanRef;
use progress::Progress;
use rayon::prelude::*;
use std::path::Path;

/// What PanosterS's statistics depend on: the data, the split and the image size.
pub(crate) fn range_stats_key(root: &Path, scans: &[ScanRef], cfg: &TrainConfig) -> Result<String> {
    let s = cfg.salsanext()?;
    Ok(format!(
        "root={} split={} scans={} arch=salsanext image={}x{}",
        root.display(),
        cfg.data.train_split,
        scans.len(),
        s.height,
        s.width
    ))
}

/// One scan's class counts, unknown labels and valid pixels.
type ScanCounts = (Vec<u64>, u64, usize);

/// The statistics of the training `scans` for PanosterS (in parallel over scans, summed in scan order);
/// shows its progress when `progress`.
pub(crate) fn pixel_stats(root: &Path, scans: &[ScanRef], cfg: &TrainConfig, progress: bool) -> Result<DatasetStats> {
    let bar = Progress::new("dataset statistics", "scans", scans.len() as u64, progress);
    let per_scan: Vec<Result<ScanCounts>> = scans
        .par_iter()
        .map(|s| {
            let raw = read_raw(s, true)?;
            let sample = range_sample(&raw, cfg, None, (s.sequence, s.frame))?;
            let (train, _, unknown) = targets_of_labels(&sample.labels);
            let mut counts = vec![0u64; model::loss::NUM_CLASSES];
            for t in train.into_iter().filter(|&t| t > 0) {
                counts[t as usize - 1] += 1;
            }
            bar.inc();
            Ok((counts, unknown as u64, sample.valid.len()))
        })
        .collect();
    bar.finish();
    let mut counts = vec![0u64; model::loss::NUM_CLASSES];
    let (mut unknown, mut pixels) = (0u64, 0usize);
    for r in per_scan {
        let (c, u, n) = r?;
        counts.iter_mut().zip(c).for_each(|(a, b)| *a += b);
        unknown += u;
        pixels += n;
    }
    let class_weights = model::loss::class_weights_from_counts(&counts)
        .with_context(|| format!("{}: class weights of the training split", root.display()))?;
    Ok(DatasetStats {
        key: range_stats_key(root, scans, cfg)?,
        neighbor_limits: Vec::new(),
        class_counts: counts,
        class_weights,
        scans: scans.len(),
        mean_points: pixels as f64 / scans.len().max(1) as f64,
        unknown_ids: unknown,
        layer_shares: Vec::new(),
    })
}

//! PanosterK's dataset statistics: the class frequencies of the subsampled, capped training points, and the
//! neighbour limit of each pyramid layer (the calibrated percentile of neighbour counts, docs/decisions.md
//! item 6).

use super::prepare::{cap_points, subsample_scan};
use crate::config::TrainConfig;
use crate::data::loader::DataRng;
use crate::data::source::read_raw;
use crate::data::targets::targets_of_labels;
use crate::data::DatasetStats;
use crate::error::{Context, Result};
use kitti::ScanRef;
use progress::Progress;
use rand::SeedableRng;
use rayon::prelude::*;
use std::path::Path;

/// The key that identifies the statistics of `scans` under `cfg`.
pub(crate) fn kpconv_stats_key(root: &Path, scans: &[ScanRef], cfg: &TrainConfig) -> Result<String> {
    let d = &cfg.data;
    let m = cfg.kpconv()?;
    Ok(format!(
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
    ))
}

/// Computes the statistics over the training `scans` (in parallel over scans; the result does not depend
/// on the thread count). The point cap uses a fixed per-scan seed, so the counts are reproducible.
pub fn kpconv_stats(root: &Path, scans: &[ScanRef], cfg: &TrainConfig, progress: bool) -> Result<DatasetStats> {
    let n = scans.len();
    let calib = cfg.data.calibration_scans;
    let calibrate_on = |i: usize| calib == 0 || calib >= n || (i * calib) / n != ((i + 1) * calib) / n;
    let bar = Progress::new("dataset statistics", "scans", n as u64, progress);
    type PerScan = (Vec<u64>, u64, usize, Option<Vec<[f32; 3]>>);
    let per_scan: Vec<Result<PerScan>> = scans
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let raw = read_raw(s, true)?;
            let mut p =
                subsample_scan(&raw, cfg.data.crop_radius, cfg.kpconv()?.first_dl, &s.velodyne.display().to_string())?;
            cap_points(&mut p, cfg.data.max_points, &mut DataRng::seed_from_u64(i as u64));
            let (train, _, unknown) = targets_of_labels(&p.labels);
            let mut counts = vec![0u64; model::loss::NUM_CLASSES];
            for t in train {
                if t > 0 {
                    counts[t as usize - 1] += 1;
                }
            }
            bar.inc();
            let len = p.len();
            Ok((counts, unknown as u64, len, calibrate_on(i).then_some(p.points)))
        })
        .collect();
    bar.finish();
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
    let pyr = cfg.kpconv()?.pyramid_config(Vec::new());
    let neighbor_limits = ops::calibrate_neighbor_limits(&clouds, &pyr, cfg.data.neighbor_percentile)
        .context("neighbour-limit calibration")?;
    let class_weights = model::loss::class_weights_from_counts(&counts)
        .with_context(|| format!("{}: class weights of the training split", root.display()))?;
    let layer_shares = layer_shares(&clouds, &pyr)?;
    Ok(DatasetStats {
        layer_shares,
        key: kpconv_stats_key(root, scans, cfg)?,
        neighbor_limits,
        class_counts: counts,
        class_weights,
        scans: n,
        mean_points: points as f64 / n as f64,
        unknown_ids: unknown,
    })
}

/// The points of each layer per point of layer 0, summed over `clouds` (the memory estimate's shares).
fn layer_shares(clouds: &[Vec<[f32; 3]>], pyr: &ops::PyramidConfig) -> Result<Vec<f64>> {
    let mut sums = vec![0usize; pyr.layers];
    for c in clouds {
        let layers = ops::layer_points(c.clone(), pyr).context("layer sizes for the memory estimate")?;
        sums.iter_mut().zip(&layers).for_each(|(s, l)| *s += l.len());
    }
    let first = sums.first().copied().unwrap_or(0).max(1) as f64;
    Ok(sums.iter().map(|&s| s as f64 / first).collect())
}

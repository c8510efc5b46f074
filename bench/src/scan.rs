//! The scan the benchmarks run on: the first labelled scan of sequence 00 of a dataset root (the real
//! SemanticKITTI sample scans), or, on machines without one, a scan of the built-in simulator.

use crate::error::Result;
use std::path::Path;
use train::data::{read_raw, RawScan};

/// The seed of the simulated scan.
const SIMULATED_SEED: u64 = 1;

/// The first labelled scan of sequence 00 under `root`, or the simulated one when `root` is `None` (or
/// holds no labelled scan there); with a label saying which.
pub(crate) fn bench_scan(root: Option<&Path>) -> Result<(RawScan, String)> {
    if let Some(root) = root {
        let scans = kitti::list_scans(root, &[0])?;
        if let Some(s) = scans.iter().find(|s| s.labels.is_file()) {
            return Ok((read_raw(s, true)?, format!("real {}", s.velodyne.display())));
        }
    }
    let (scan, labels) = sim::simulate_scan(SIMULATED_SEED, &Default::default());
    let raw = RawScan { xyz: scan.xyz, remission: scan.remission, labels };
    Ok((raw, format!("simulated seed {SIMULATED_SEED}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulated_scan_is_big_enough_for_the_kpconv_benches() {
        let (raw, what) = bench_scan(None).unwrap();
        let sub = ops::grid_subsample_points(&raw.xyz, 0.06).unwrap();
        assert!(sub.len() >= 80_000, "{what}: {} points after subsampling", sub.len());
        assert_eq!(raw.labels.len(), raw.xyz.len());
    }

    #[test]
    fn a_missing_dataset_is_an_error_naming_the_folder() {
        let e = bench_scan(Some(Path::new("/nonexistent/kitti"))).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/kitti"), "{e}");
    }
}

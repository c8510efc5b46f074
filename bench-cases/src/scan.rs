//! The scan the benchmarks run on: the first real SemanticKITTI sample scan (read by eval's scan reader),
//! or a synthetic LiDAR-like one on machines without the sample data.

use crate::error::Result;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

/// The velodyne scan `sequences/00/velodyne/000000.bin` under a dataset root.
pub fn first_sample_scan(root: &Path) -> PathBuf {
    root.join("sequences/00/velodyne/000000.bin")
}

/// A synthetic LiDAR-like scan (for machines without the sample data): 64 rings of 2,400 beams over a
/// ground plane with relief and walls, 153,600 points, about 85k after subsampling at 0.06 m (a real
/// HDL-64 scan: 124k raw, 84k subsampled).
pub fn synthetic_scan(seed: u64) -> Vec<[f32; 3]> {
    const BEAMS: usize = 2400;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = Vec::with_capacity(64 * BEAMS);
    for ring in 0..64 {
        let elev = (-24.8f32 + ring as f32 * 0.42).to_radians();
        for b in 0..BEAMS {
            let az = b as f32 / BEAMS as f32 * std::f32::consts::TAU + rng.random::<f32>() * 1e-3;
            let (s, c) = az.sin_cos();
            // Distance to the ground from a sensor 1.73 m high, else to a wall ring at 6-30 m.
            let wall = 6.0 + 24.0 * (0.5 + 0.5 * (3.0 * az).sin());
            let ground = if elev < 0.0 { 1.73 / (-elev).tan() } else { f32::INFINITY };
            let d = ground.min(wall / elev.cos().max(1e-3)).min(80.0);
            let n = 0.01 * (rng.random::<f32>() - 0.5);
            pts.push([d * elev.cos() * c + n, d * elev.cos() * s + n, d * elev.sin() + 0.05 * (0.3 * d * c).sin()]);
        }
    }
    pts
}

/// The raw xyz of the first sample scan under `root`, or the synthetic scan when `root` is `None`;
/// with a label saying which.
pub fn scan_or_synthetic(root: Option<&Path>) -> Result<(Vec<[f32; 3]>, String)> {
    match root {
        Some(r) => {
            let p = first_sample_scan(r);
            Ok((kitti::read_scan(&p)?.xyz, p.display().to_string()))
        }
        None => Ok((synthetic_scan(0), "synthetic".to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_scan_is_big_enough_for_the_kpconv_benches() {
        let sub = ops::grid_subsample_points(&synthetic_scan(0), 0.06).unwrap();
        assert!(sub.len() >= 80_000, "{} points after subsampling", sub.len());
    }

    #[test]
    fn a_missing_scan_is_an_error_naming_the_file() {
        let e = scan_or_synthetic(Some(Path::new("/nonexistent/kitti"))).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/kitti/sequences/00/velodyne/000000.bin"), "{e}");
    }
}

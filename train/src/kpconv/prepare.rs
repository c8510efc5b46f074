//! A scan reduced to what the network sees: the crop around the sensor, the grid subsampling and the point cap.

use crate::data::source::RawScan;
use crate::error::{Context, Result, TrainError};
use rand::Rng;

/// A scan after cropping and subsampling (and, for training, the cap), before augmentation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prepared {
    /// Voxel barycentres, sensor frame, in voxel-index order.
    pub points: Vec<[f32; 3]>,
    /// Mean remission of each voxel.
    pub remission: Vec<f32>,
    /// Majority full 32-bit label of each voxel (empty when the scan had none).
    pub labels: Vec<u32>,
}

impl Prepared {
    /// Number of points.
    pub(crate) fn len(&self) -> usize {
        self.points.len()
    }

    /// True when no point is left.
    pub(crate) fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Indices of the raw points within `radius` metres of the sensor (3-D distance).
pub(crate) fn crop_indices(xyz: &[[f32; 3]], radius: f64) -> Vec<u32> {
    let r2 = radius * radius;
    (0..xyz.len() as u32)
        .filter(|&i| {
            let p = xyz[i as usize];
            (p[0] as f64).powi(2) + (p[1] as f64).powi(2) + (p[2] as f64).powi(2) < r2
        })
        .collect()
}

/// Crops `raw` to `radius` and grid-subsamples it at `dl` (labels by majority of the full 32-bit value).
/// `what` names the scan in errors.
pub fn subsample_scan(raw: &RawScan, radius: f64, dl: f64, what: &str) -> Result<Prepared> {
    let keep = crop_indices(&raw.xyz, radius);
    if keep.is_empty() {
        return Err(TrainError::invalid(
            what,
            format!("no point within {radius} m of the sensor ({} points in the scan)", raw.xyz.len()),
        ));
    }
    let pts: Vec<[f32; 3]> = keep.iter().map(|&i| raw.xyz[i as usize]).collect();
    let rem: Vec<f32> = keep.iter().map(|&i| raw.remission[i as usize]).collect();
    let labels: Option<Vec<u32>> =
        (!raw.labels.is_empty()).then(|| keep.iter().map(|&i| raw.labels[i as usize]).collect());
    let s = ops::grid_subsample(&pts, &rem, 1, labels.as_deref(), dl as f32).context(what)?;
    Ok(Prepared { points: s.points, remission: s.features, labels: s.labels })
}

/// Keeps a random subset of `max` points (in their original order) when there are more.
pub fn cap_points(p: &mut Prepared, max: usize, rng: &mut impl Rng) {
    let n = p.len();
    if n <= max {
        return;
    }
    let mut idx = rand::seq::index::sample(rng, n, max).into_vec();
    idx.sort_unstable();
    p.points = idx.iter().map(|&i| p.points[i]).collect();
    p.remission = idx.iter().map(|&i| p.remission[i]).collect();
    if !p.labels.is_empty() {
        p.labels = idx.iter().map(|&i| p.labels[i]).collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn crop_subsample_and_cap() {
        // Two points in one 1 m voxel (car instance 3 twice), one in another (road), one beyond the crop.
        let raw = RawScan {
            xyz: vec![[1.1, 1.1, 0.1], [1.2, 1.3, 0.2], [1.1, 1.1, 0.15], [3.5, 0.2, 0.0], [60.0, 0.0, 0.0]],
            remission: vec![0.2, 0.4, 0.6, 0.9, 1.0],
            labels: vec![(3 << 16) | 10, (3 << 16) | 10, 40, 40, 50],
        };
        let p = subsample_scan(&raw, 50.0, 1.0, "scan x").unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p.labels, vec![(3 << 16) | 10, 40]);
        assert!((p.remission[0] - 0.4).abs() < 1e-6);
        assert!((p.points[0][2] - 0.15).abs() < 1e-6);
        let e = subsample_scan(&raw, 0.5, 1.0, "scan x").unwrap_err().to_string();
        assert!(e.contains("scan x") && e.contains("no point within"), "{e}");
        let mut big = Prepared {
            points: (0..100).map(|i| [i as f32, 0.0, 0.0]).collect(),
            remission: vec![0.0; 100],
            labels: (0..100).collect(),
        };
        cap_points(&mut big, 30, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        assert_eq!(big.len(), 30);
        assert!(big.labels.windows(2).all(|w| w[0] < w[1]));
        assert!(big.points.iter().zip(&big.labels).all(|(p, &l)| p[0] == l as f32));
    }
}

//! Grid subsampling: one output point per occupied voxel (barycentre, mean features, majority label).
//!
//! The grid is axis-aligned with origin `floor(min_corner / dl) * dl` (KPConv's C++ subsampler). Output
//! voxels are sorted by their (x, y, z) index, lexicographically, so the result does not depend on a hash
//! map's order or on the thread count; sums run in input order within each voxel, in f64.

use crate::error::{check_finite_points, check_len, OpsError, Result};
use rayon::prelude::*;

/// The subsampled cloud: one row per occupied voxel, in voxel-index order.
#[derive(Clone, Debug, PartialEq)]
pub struct Subsampled {
    /// Barycentre of each voxel's points, `[M]`.
    pub points: Vec<[f32; 3]>,
    /// Mean of each voxel's features, `[M, feature_dim]` row-major (empty when `feature_dim` is 0).
    pub features: Vec<f32>,
    /// Feature columns per point.
    pub(crate) feature_dim: usize,
    /// Majority label of each voxel (ties go to the smallest label), `[M]`; empty when no labels were given.
    pub labels: Vec<u32>,
    /// Number of input points in each voxel, `[M]`.
    pub(crate) counts: Vec<u32>,
}

/// Voxels of one cloud, sorted: `order` is the input indices grouped by voxel, `starts[v]..starts[v+1]`
/// the range of voxel `v` in `order`.
struct Voxels {
    order: Vec<u32>,
    starts: Vec<usize>,
}

const OP: &str = "grid_subsample";

fn voxelize(points: &[[f32; 3]], dl: f32) -> Result<Voxels> {
    if points.is_empty() {
        return Err(OpsError::new(OP, "points is empty (a scan with no points)"));
    }
    if points.len() > u32::MAX as usize {
        return Err(OpsError::new(OP, format!("points has {} rows, more than 2^32 - 1", points.len())));
    }
    if !(dl.is_finite() && dl > 0.0) {
        return Err(OpsError::new(OP, format!("voxel size dl = {dl} must be finite and > 0")));
    }
    check_finite_points(OP, "points", points)?;
    let dl = dl as f64;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d] as f64);
            hi[d] = hi[d].max(p[d] as f64);
        }
    }
    let origin = lo.map(|v| (v / dl).floor() * dl);
    let cell = |v: f64, d: usize| ((v - origin[d]) / dl).floor().max(0.0) as u64;
    let dims: Vec<u64> = (0..3).map(|d| cell(hi[d], d) + 1).collect();
    let total = dims[0].checked_mul(dims[1]).and_then(|v| v.checked_mul(dims[2])).filter(|&v| v < (1u64 << 63));
    if total.is_none() {
        return Err(OpsError::new(
            OP,
            format!("the cloud spans {:?} voxels of dl = {dl}: too many to index (extent {:?} .. {:?})", dims, lo, hi),
        ));
    }
    let mut keyed: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let ix = cell(p[0] as f64, 0);
            let iy = cell(p[1] as f64, 1);
            let iz = cell(p[2] as f64, 2);
            ((ix * dims[1] + iy) * dims[2] + iz, i as u32)
        })
        .collect();
    // (key, index) pairs are unique, so the unstable sort has one possible result.
    keyed.par_sort_unstable();
    let mut starts = Vec::with_capacity(keyed.len() / 4 + 2);
    for (j, w) in keyed.iter().enumerate() {
        if j == 0 || w.0 != keyed[j - 1].0 {
            starts.push(j);
        }
    }
    starts.push(keyed.len());
    Ok(Voxels { order: keyed.into_iter().map(|(_, i)| i).collect(), starts })
}

fn barycentre(points: &[[f32; 3]], members: &[u32]) -> [f32; 3] {
    let mut s = [0f64; 3];
    for &i in members {
        for d in 0..3 {
            s[d] += points[i as usize][d] as f64;
        }
    }
    let n = members.len() as f64;
    s.map(|v| (v / n) as f32)
}

fn majority(labels: &[u32], members: &[u32], scratch: &mut Vec<u32>) -> u32 {
    scratch.clear();
    scratch.extend(members.iter().map(|&i| labels[i as usize]));
    scratch.sort_unstable();
    let (mut best, mut best_n) = (scratch[0], 0usize);
    let mut j = 0;
    while j < scratch.len() {
        let mut e = j;
        while e < scratch.len() && scratch[e] == scratch[j] {
            e += 1;
        }
        // Ascending labels and a strict `>`: a tie keeps the smaller label.
        if e - j > best_n {
            best = scratch[j];
            best_n = e - j;
        }
        j = e;
    }
    best
}

/// Grid-subsamples a cloud at voxel size `dl`: barycentres, mean features (`[N, feature_dim]` row-major)
/// and, when `labels` is given, majority labels (ties to the smallest label). Output sorted by voxel key.
pub fn grid_subsample(
    points: &[[f32; 3]],
    features: &[f32],
    feature_dim: usize,
    labels: Option<&[u32]>,
    dl: f32,
) -> Result<Subsampled> {
    check_len(OP, "features", features, points.len(), feature_dim)?;
    if let Some(l) = labels {
        if l.len() != points.len() {
            return Err(OpsError::new(OP, format!("labels has {} entries, points has {} rows", l.len(), points.len())));
        }
    }
    let vox = voxelize(points, dl)?;
    let nv = vox.starts.len() - 1;
    let members = |v: usize| &vox.order[vox.starts[v]..vox.starts[v + 1]];
    let out_points: Vec<[f32; 3]> = (0..nv).into_par_iter().map(|v| barycentre(points, members(v))).collect();
    let mut out_features = vec![0f32; nv * feature_dim];
    if feature_dim > 0 {
        out_features.par_chunks_mut(feature_dim).enumerate().for_each_init(
            || vec![0f64; feature_dim],
            |acc, (v, row)| {
                acc.iter_mut().for_each(|a| *a = 0.0);
                let m = members(v);
                for &i in m {
                    let f = &features[i as usize * feature_dim..][..feature_dim];
                    for (a, &x) in acc.iter_mut().zip(f) {
                        *a += x as f64;
                    }
                }
                for (o, a) in row.iter_mut().zip(acc.iter()) {
                    *o = (*a / m.len() as f64) as f32;
                }
            },
        );
    }
    let out_labels = match labels {
        None => Vec::new(),
        Some(l) => (0..nv).into_par_iter().map_init(Vec::new, |scratch, v| majority(l, members(v), scratch)).collect(),
    };
    let counts = (0..nv).map(|v| members(v).len() as u32).collect();
    Ok(Subsampled { points: out_points, features: out_features, feature_dim, labels: out_labels, counts })
}

/// Grid-subsamples points only (the pyramid's pooling layers): the voxel barycentres, in voxel-key order.
pub fn grid_subsample_points(points: &[[f32; 3]], dl: f32) -> Result<Vec<[f32; 3]>> {
    let vox = voxelize(points, dl)?;
    Ok((0..vox.starts.len() - 1)
        .into_par_iter()
        .map(|v| barycentre(points, &vox.order[vox.starts[v]..vox.starts[v + 1]]))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barycentres_means_and_majority_labels() {
        // Two voxels of size 1: {(0.1,0.1,0.1), (0.3,0.5,0.9)} and {(1.5,0.2,0.2)}, plus a third point in
        // the first voxel; labels 7, 3, 3 in voxel 0 (majority 3) and 9 in voxel 1.
        let pts = [[1.5, 0.2, 0.2], [0.1, 0.1, 0.1], [0.3, 0.5, 0.9], [0.2, 0.3, 0.5]];
        let feats = [10.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let labels = [9, 7, 3, 3];
        let s = grid_subsample(&pts, &feats, 2, Some(&labels), 1.0).unwrap();
        assert_eq!(s.points.len(), 2);
        assert_eq!(s.counts, vec![3, 1]);
        let b = s.points[0];
        assert!((b[0] - 0.2).abs() < 1e-6 && (b[1] - 0.3).abs() < 1e-6 && (b[2] - 0.5).abs() < 1e-6);
        assert_eq!(s.points[1], [1.5, 0.2, 0.2]);
        assert_eq!(s.features, vec![4.0, 5.0, 10.0, 1.0]);
        assert_eq!(s.labels, vec![3, 9]);
    }

    #[test]
    fn label_ties_go_to_the_smallest_label() {
        let pts = [[0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [0.3, 0.3, 0.3], [0.4, 0.4, 0.4]];
        let s = grid_subsample(&pts, &[], 0, Some(&[5, 2, 5, 2]), 1.0).unwrap();
        assert_eq!(s.labels, vec![2]);
        let s = grid_subsample(&pts, &[], 0, Some(&[8, 8, 1, 4]), 1.0).unwrap();
        assert_eq!(s.labels, vec![8]);
    }

    #[test]
    fn output_is_sorted_by_voxel_and_independent_of_input_order_and_threads() {
        let mut pts: Vec<[f32; 3]> = (0..5000)
            .map(|i| {
                let t = i as f32 * 0.37;
                [t.sin() * 7.0, (t * 1.3).cos() * 5.0, (i % 17) as f32 * 0.11 - 0.9]
            })
            .collect();
        let a = grid_subsample_points(&pts, 0.5).unwrap();
        pts.reverse();
        let run = |n: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| grid_subsample_points(&pts, 0.5).unwrap())
        };
        let b1 = run(1);
        let b2 = run(2);
        assert_eq!(b1, b2);
        assert_eq!(a.len(), b1.len());
        // Same voxels in the same order; barycentres agree up to summation order.
        for (p, q) in a.iter().zip(&b1) {
            for d in 0..3 {
                assert!((p[d] - q[d]).abs() < 1e-5);
            }
        }
        // Every voxel holds one output point: consecutive outputs never share a voxel.
        let key = |p: &[f32; 3]| p.map(|v| (v / 0.5).floor() as i64);
        for w in a.windows(2) {
            assert!(key(&w[0]) < key(&w[1]), "{:?} !< {:?}", w[0], w[1]);
        }
    }

    #[test]
    fn bad_input_is_an_error_naming_the_problem() {
        let e = grid_subsample(&[], &[], 0, None, 0.1).unwrap_err();
        assert!(e.message().contains("empty"), "{e}");
        let e = grid_subsample(&[[0.0, f32::NAN, 0.0]], &[], 0, None, 0.1).unwrap_err();
        assert!(e.message().contains("points row 0"), "{e}");
        let e = grid_subsample(&[[0.0; 3]], &[1.0], 2, None, 0.1).unwrap_err();
        assert!(e.message().contains("features has 1 values"), "{e}");
        let e = grid_subsample(&[[0.0; 3]], &[], 0, Some(&[1, 2]), 0.1).unwrap_err();
        assert!(e.message().contains("labels has 2"), "{e}");
        let e = grid_subsample(&[[0.0; 3]], &[], 0, None, 0.0).unwrap_err();
        assert!(e.message().contains("dl"), "{e}");
    }
}

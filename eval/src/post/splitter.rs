//! post_splitter: split instances that are too large for their predicted class by DBSCAN on their points.

use super::config::SplitterConfig;
use super::dbscan::dbscan;
use super::instances::{extent, thing_instances, MAX_INSTANCE_ID};
use super::spatial::PointTree;

/// Splits every thing instance whose extent exceeds its class's limit into its DBSCAN clusters: the
/// largest cluster keeps the id, the others get fresh ids above every id in use (none beyond
/// [`MAX_INSTANCE_ID`]: once they run out, further instances are left whole). Returns the number of
/// new instances made.
pub(crate) fn split_instances(
    cfg: &SplitterConfig,
    points: &[[f32; 3]],
    sem: &[u8],
    inst: &mut [u32],
) -> crate::Result<usize> {
    let mut next_id = inst.iter().copied().max().unwrap_or(0).saturating_add(1);
    let mut made = 0usize;
    for ((class, _id), idx) in thing_instances(sem, inst) {
        let limit = cfg.limits[class as usize - 1];
        let e = extent(points, &idx);
        if e.length <= limit.length && e.width <= limit.width {
            continue;
        }
        let pts: Vec<[f32; 3]> = idx.iter().map(|&i| points[i]).collect();
        let labels = attach_noise(&pts, dbscan(&pts, cfg.eps, cfg.min_samples)?)?;
        let n_clusters = labels.iter().copied().max().map_or(0, |m| m as usize + 1);
        if n_clusters < 2 {
            continue;
        }
        let mut sizes = vec![0usize; n_clusters];
        for &l in &labels {
            sizes[l as usize] += 1;
        }
        // The largest cluster (the first one on ties) keeps the id.
        let keep = (0..n_clusters).max_by_key(|&c| (sizes[c], std::cmp::Reverse(c))).unwrap_or(0);
        let mut new_ids = vec![None; n_clusters];
        for (c, slot) in new_ids.iter_mut().enumerate() {
            if c != keep && next_id <= MAX_INSTANCE_ID {
                *slot = Some(next_id);
                next_id += 1;
                made += 1;
            }
        }
        for (k, &i) in idx.iter().enumerate() {
            if let Some(id) = new_ids[labels[k] as usize] {
                inst[i] = id;
            }
        }
    }
    Ok(made)
}

/// Gives each DBSCAN noise point the cluster of its nearest clustered point (all noise: one cluster 0).
fn attach_noise(pts: &[[f32; 3]], labels: Vec<Option<u32>>) -> crate::Result<Vec<u32>> {
    let clustered: Vec<usize> = (0..pts.len()).filter(|&i| labels[i].is_some()).collect();
    if clustered.is_empty() {
        return Ok(vec![0; pts.len()]);
    }
    let cpts: Vec<[f32; 3]> = clustered.iter().map(|&i| pts[i]).collect();
    let tree = PointTree::new(&cpts, "post_splitter")?;
    Ok(labels
        .iter()
        .enumerate()
        .map(|(i, l)| match l {
            Some(c) => *c,
            None => tree.nearest(&pts[i]).and_then(|(_, j)| labels[clustered[j as usize]]).unwrap_or(0),
        })
        .collect())
}

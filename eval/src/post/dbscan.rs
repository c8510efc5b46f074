//! DBSCAN (Ester et al. 1996) on kiddo radius neighbours, deterministic: clusters are grown from core
//! points in index order, so a border point reachable from two clusters joins the one found first.

use super::spatial::PointTree;
use rayon::prelude::*;

/// DBSCAN labels: `Some(cluster)` numbered 0.. in order of discovery, `None` for noise.
///
/// A point is a core point when at least `min_samples` points (itself included, as in scikit-learn)
/// lie within `eps`. With `min_samples <= 1` every point is core and the clusters are the connected
/// components of the `eps`-neighbourhood graph. Errors on non-finite coordinates.
pub(crate) fn dbscan(points: &[[f32; 3]], eps: f32, min_samples: usize) -> crate::Result<Vec<Option<u32>>> {
    if !(eps.is_finite() && eps >= 0.0) {
        return Err(crate::EvalError::invalid("dbscan", format!("eps must be a finite distance >= 0, got {eps}")));
    }
    let tree = PointTree::new(points, "dbscan")?;
    // Neighbour lists in parallel (each is sorted by index, so the result does not depend on threads).
    let neighbours: Vec<Vec<u32>> = points.par_iter().map(|p| tree.within(p, eps)).collect();
    let core: Vec<bool> = neighbours.iter().map(|n| n.len() >= min_samples).collect();
    let mut labels: Vec<Option<u32>> = vec![None; points.len()];
    let mut next = 0u32;
    let mut stack: Vec<usize> = Vec::new();
    for seed in 0..points.len() {
        if labels[seed].is_some() || !core[seed] {
            continue;
        }
        labels[seed] = Some(next);
        stack.push(seed);
        while let Some(i) = stack.pop() {
            for &j in &neighbours[i] {
                let j = j as usize;
                if labels[j].is_none() {
                    labels[j] = Some(next);
                    if core[j] {
                        stack.push(j);
                    }
                }
            }
        }
        next += 1;
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(c: [f32; 3], n: usize, step: f32) -> Vec<[f32; 3]> {
        (0..n).map(|i| [c[0] + step * (i % 5) as f32, c[1] + step * (i / 5) as f32, c[2]]).collect()
    }

    #[test]
    fn finds_two_blobs_and_noise() {
        let mut pts = blob([0.0, 0.0, 0.0], 20, 0.1);
        pts.extend(blob([5.0, 0.0, 0.0], 15, 0.1));
        pts.push([2.5, 2.5, 0.0]); // isolated
        let labels = dbscan(&pts, 0.15, 3).unwrap();
        assert!(labels[..20].iter().all(|&l| l == Some(0)));
        assert!(labels[20..35].iter().all(|&l| l == Some(1)));
        assert_eq!(labels[35], None);
        // With min_samples 1 the isolated point is its own cluster.
        let labels = dbscan(&pts, 0.15, 1).unwrap();
        assert_eq!(labels[35], Some(2));
    }

    #[test]
    fn border_points_and_determinism() {
        // A chain a - b - c where only b has 3 neighbours (itself, a, c): a and c are border points.
        let pts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [9.0, 0.0, 0.0]];
        let labels = dbscan(&pts, 1.0, 3).unwrap();
        assert_eq!(labels, vec![Some(0), Some(0), Some(0), None]);
        let mut many = blob([0.0, 0.0, 0.0], 400, 0.07);
        many.extend(blob([3.0, 1.0, 0.5], 300, 0.09));
        let a = dbscan(&many, 0.1, 4).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let b = pool.install(|| dbscan(&many, 0.1, 4).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn bad_and_empty_input() {
        assert!(dbscan(&[], 0.5, 2).unwrap().is_empty());
        let err = dbscan(&[[0.0, f32::NAN, 0.0]], 0.5, 2).unwrap_err().to_string();
        assert!(err.contains("point 0") && err.contains("non-finite"), "{err}");
        assert!(dbscan(&[[0.0; 3]], f32::NAN, 2).is_err());
    }
}

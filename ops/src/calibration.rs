//! Neighbour-limit calibration: per layer, a percentile (KPConv: the 90th) of the uncapped neighbour counts
//! over a set of clouds, used as the number of neighbour slots H of that layer.

use crate::error::{OpsError, Result};
use crate::neighbors::SupportTree;
use crate::pyramid::{layer_points, PyramidConfig};

/// Per layer, the smallest count `c` such that at least `fraction` of all layer points (over all clouds)
/// have at most `c` neighbours within the layer's conv radius (KPConv's `neighborhood_limits` rule); at
/// least 1. `clouds` are layer-0 clouds (already subsampled at `cfg.first_dl`); `cfg.neighbor_limits` is
/// ignored.
pub fn calibrate_neighbor_limits(clouds: &[Vec<[f32; 3]>], cfg: &PyramidConfig, fraction: f64) -> Result<Vec<usize>> {
    const OP: &str = "calibrate_neighbor_limits";
    if clouds.is_empty() {
        return Err(OpsError::new(OP, "no clouds to calibrate on"));
    }
    if !(fraction > 0.0 && fraction <= 1.0) {
        return Err(OpsError::new(OP, format!("fraction = {fraction} must be in (0, 1]")));
    }
    let mut hist: Vec<Vec<u64>> = vec![Vec::new(); cfg.layers];
    for cloud in clouds {
        let layers = layer_points(cloud.clone(), cfg)?;
        for (l, pts) in layers.iter().enumerate() {
            let counts = SupportTree::new(pts)?.count_within(pts, cfg.radius(l))?;
            let h = &mut hist[l];
            for c in counts {
                let c = c as usize;
                if c >= h.len() {
                    h.resize(c + 1, 0);
                }
                h[c] += 1;
            }
        }
    }
    Ok(hist.iter().map(|h| percentile_of_histogram(h, fraction).max(1)).collect())
}

/// The smallest value `c` with `sum(h[..=c]) >= fraction * sum(h)`.
fn percentile_of_histogram(h: &[u64], fraction: f64) -> usize {
    let total: u64 = h.iter().sum();
    let need = fraction * total as f64;
    let mut acc = 0u64;
    for (c, &n) in h.iter().enumerate() {
        acc += n;
        if acc as f64 >= need {
            return c;
        }
    }
    h.len().saturating_sub(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid_subsample::grid_subsample_points;

    #[test]
    fn histogram_percentile_rule() {
        // Counts 1,2,2,3,...: values 0..=4 with frequencies 0,1,2,3,4 (10 points).
        let h = [0, 1, 2, 3, 4];
        assert_eq!(percentile_of_histogram(&h, 0.9), 4);
        assert_eq!(percentile_of_histogram(&h, 0.6), 3);
        assert_eq!(percentile_of_histogram(&h, 0.3), 2);
        assert_eq!(percentile_of_histogram(&h, 0.1), 1);
    }

    #[test]
    fn limits_are_the_90th_percentile_of_counts() {
        let cfg = PyramidConfig { layers: 3, ..Default::default() };
        let clouds: Vec<Vec<[f32; 3]>> =
            (1..3).map(|s| grid_subsample_points(&crate::pyramid::tests::scene(s), cfg.first_dl).unwrap()).collect();
        let lim = calibrate_neighbor_limits(&clouds, &cfg, 0.9).unwrap();
        assert_eq!(lim.len(), 3);
        for (l, &lim_l) in lim.iter().enumerate() {
            let mut all = Vec::new();
            for c in &clouds {
                let pts = &layer_points(c.clone(), &cfg).unwrap()[l];
                all.extend(SupportTree::new(pts).unwrap().count_within(pts, cfg.radius(l)).unwrap());
            }
            all.sort_unstable();
            let below = all.iter().filter(|&&c| c as usize <= lim_l).count();
            let strictly_below = all.iter().filter(|&&c| (c as usize) < lim_l).count();
            assert!(below as f64 >= 0.9 * all.len() as f64, "layer {l}");
            assert!((strictly_below as f64) < 0.9 * all.len() as f64, "layer {l}");
        }
        assert!(calibrate_neighbor_limits(&[], &cfg, 0.9).is_err());
    }
}

//! How rough the ground classes are: the spread of the points' heights in small cells of the ground, per class.
//! Real grass spreads its returns over a few centimetres, asphalt and concrete over a few millimetres (the
//! sensor's own noise); the statistic compares the simulator's ground texture with the real scans'
//! ([`super::stats::ScanStatistics`]).

use kitti::{raw_to_train, unpack_label, Scan};
use std::collections::BTreeMap;

/// Side of a ground cell (metres).
pub(crate) const CELL: f64 = 0.5;
/// Horizontal distances (metres) whose points count: near enough for several points per cell, far enough
/// that no cell straddles the ring pattern's densest part.
pub(crate) const DISTANCES: (f64, f64) = (5.0, 15.0);
/// Fewest points of one class for a cell to count.
pub(crate) const MIN_POINTS: u32 = 8;
/// Width of a bin of the spread histogram (metres).
pub(crate) const SPREAD_BIN: f64 = 0.001;
/// Number of bins of the spread histogram; spreads of 10 cm or more fall in the last one.
pub(crate) const SPREAD_BINS: usize = 100;

/// Per training id, the histogram of the standard deviation of the heights of its points in each
/// [`CELL`]-wide cell (cells with at least [`MIN_POINTS`] points of it, [`DISTANCES`] from the sensor).
pub(crate) fn height_spreads(scan: &Scan, labels: &[u32], classes: usize) -> Vec<Vec<u64>> {
    // (class, cell x, cell y) -> (points, sum of z, sum of z^2); a BTreeMap keeps the order deterministic
    let mut cells: BTreeMap<(u8, i64, i64), (u32, f64, f64)> = BTreeMap::new();
    for (p, &l) in scan.xyz.iter().zip(labels) {
        let Some(t) = raw_to_train(unpack_label(l).0).filter(|&t| t > 0) else { continue };
        let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
        let rho = x.hypot(y);
        if rho < DISTANCES.0 || rho >= DISTANCES.1 {
            continue;
        }
        let key = (t, (x / CELL).floor() as i64, (y / CELL).floor() as i64);
        let c = cells.entry(key).or_insert((0, 0.0, 0.0));
        *c = (c.0 + 1, c.1 + z, c.2 + z * z);
    }
    let mut hist = vec![vec![0u64; SPREAD_BINS]; classes];
    for ((t, _, _), (n, s, s2)) in cells {
        if n < MIN_POINTS || t as usize >= classes {
            continue;
        }
        let mean = s / n as f64;
        let sd = (s2 / n as f64 - mean * mean).max(0.0).sqrt();
        hist[t as usize][((sd / SPREAD_BIN) as usize).min(SPREAD_BINS - 1)] += 1;
    }
    hist
}

#[cfg(test)]
mod tests {
    use super::*;
    use kitti::pack_label;

    #[test]
    fn a_rough_cell_spreads_more_than_a_flat_one() {
        // 10 road points on a flat cell at 10 m, 10 terrain points alternating 2 cm up and down at 8 m, and
        // 10 terrain points at 3 m (too near to count)
        let mut xyz = Vec::new();
        let mut labels = Vec::new();
        for i in 0..10 {
            let d = i as f32 * 0.04;
            xyz.push([10.1 + d, 0.1, -1.73]);
            labels.push(pack_label(40, 0));
            xyz.push([8.1 + d, 0.1, -1.73 + if i % 2 == 0 { 0.02 } else { -0.02 }]);
            labels.push(pack_label(72, 0));
            xyz.push([3.1 + d, 0.1, -1.73]);
            labels.push(pack_label(72, 0));
        }
        let scan = Scan { remission: vec![0.3; xyz.len()], xyz };
        let h = height_spreads(&scan, &labels, 20);
        let road = raw_to_train(40).unwrap() as usize;
        let terrain = raw_to_train(72).unwrap() as usize;
        assert_eq!(h[road][0], 1, "one flat road cell");
        assert_eq!(h[terrain][19] + h[terrain][20], 1, "one terrain cell spread 2 cm; the near one does not count");
        assert_eq!(h.iter().map(|c| c.iter().sum::<u64>()).sum::<u64>(), 2);
    }
}

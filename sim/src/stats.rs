//! Scan statistics that compare the simulator with real scans: points per scan, the range histogram, points
//! per laser ring, points per car against distance, the class shares, the remission readings (overall,
//! exact zeros against range, per class) and the ground classes' roughness (`super::roughness`)
//! (`panoster synth --stats --compare`, and the test that keeps synthetic and real close).
//!
//! A point's ring is the beam of [`SensorConfig::elevations`] nearest to its elevation angle seen from the
//! sensor's optical centre. Real lasers sit a few centimetres off that centre, so nearby real points can land
//! one ring off; the shares per block of rings are what the comparison uses.

use super::dataset::{class_histogram, scan_seed, SynthConfig};
use super::roughness::{height_spreads, SPREAD_BIN, SPREAD_BINS};
use super::sensor::SensorConfig;
use super::simulate_scan;
use crate::{Result, SimError};
use kitti::{list_scans, raw_to_train, read_labels, read_scan, unpack_label, Scan, CLASS_NAMES, NUM_TRAIN_IDS};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Width of a range bin (metres, 3-D distance from the sensor).
pub(crate) const RANGE_BIN: f64 = 5.0;
/// Number of range bins; the last one holds everything from `RANGE_BINS - 1` bins on.
pub(crate) const RANGE_BINS: usize = 16;
/// Distance bands (metres) of the points-per-car table: [0, 10), [10, 20), .. and 50 m on.
pub(crate) const CAR_BANDS: [f64; 6] = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0];
/// Rings per row of the ring table.
pub(crate) const RINGS_PER_ROW: usize = 8;
/// Width of a remission bin; readings of 1 or more fall in the last bin.
pub(crate) const REMISSION_BIN: f64 = 0.02;
/// Number of remission bins (covering [0, 1)).
pub(crate) const REMISSION_BINS: usize = 50;
/// Training id of the car class.
const CAR: u8 = 1;

/// Counts over a set of scans (synthetic or real).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ScanStatistics {
    /// Scans added.
    pub scans: usize,
    /// Points over all scans.
    pub(crate) points: u64,
    /// Points per range bin ([`RANGE_BIN`] m wide).
    pub(crate) range_points: Vec<u64>,
    /// Points per ring (beam index, top beam first).
    pub(crate) ring_points: Vec<u64>,
    /// Scans that came with labels (the class and car counts are over these).
    pub labeled_scans: usize,
    /// Points per training id over the labeled scans (index 0 = unlabeled or ignored).
    pub class_points: Vec<u64>,
    /// (distance of the centroid from the sensor, points) of every car instance in the labeled scans.
    pub cars: Vec<(f64, u64)>,
    /// Points per remission bin ([`REMISSION_BIN`] wide).
    pub(crate) remission_points: Vec<u64>,
    /// Points per range bin whose remission reads exactly 0 (a return too weak for the sensor's reading).
    pub(crate) zero_remission: Vec<u64>,
    /// Per training id, points per remission bin over the labeled scans.
    pub(crate) class_remission: Vec<Vec<u64>>,
    /// Per training id, ground cells per bin of their height spread over the labeled scans
    /// ([`super::roughness::height_spreads`]).
    pub(crate) height_spread: Vec<Vec<u64>>,
}

impl ScanStatistics {
    /// Empty counts.
    pub(crate) fn new() -> ScanStatistics {
        ScanStatistics {
            range_points: vec![0; RANGE_BINS],
            ring_points: vec![0; SensorConfig::default().beams],
            class_points: vec![0; NUM_TRAIN_IDS],
            remission_points: vec![0; REMISSION_BINS],
            zero_remission: vec![0; RANGE_BINS],
            class_remission: vec![vec![0; REMISSION_BINS]; NUM_TRAIN_IDS],
            height_spread: vec![vec![0; SPREAD_BINS]; NUM_TRAIN_IDS],
            ..ScanStatistics::default()
        }
    }

    /// Adds one scan and, when given, its labels (one per point; the caller checked the length).
    pub(crate) fn add(&mut self, scan: &Scan, labels: Option<&[u32]>) {
        let elevations = SensorConfig::default().elevations();
        self.scans += 1;
        self.points += scan.len() as u64;
        for (p, &rem) in scan.xyz.iter().zip(&scan.remission) {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let rho = x.hypot(y);
            let range = rho.hypot(z);
            let bin = ((range / RANGE_BIN) as usize).min(RANGE_BINS - 1);
            self.range_points[bin] += 1;
            self.ring_points[nearest_ring(&elevations, z.atan2(rho))] += 1;
            self.remission_points[remission_bin(rem)] += 1;
            if rem == 0.0 {
                self.zero_remission[bin] += 1;
            }
        }
        let Some(labels) = labels else { return };
        self.labeled_scans += 1;
        for (&l, &rem) in labels.iter().zip(&scan.remission) {
            let t = raw_to_train(unpack_label(l).0).unwrap_or(0) as usize;
            self.class_remission[t][remission_bin(rem)] += 1;
        }
        for (t, n) in self.class_points.iter_mut().zip(class_histogram(labels)) {
            *t += n;
        }
        for (t, h) in self.height_spread.iter_mut().zip(height_spreads(scan, labels, NUM_TRAIN_IDS)) {
            t.iter_mut().zip(h).for_each(|(a, b)| *a += b);
        }
        // car instances: the full label (raw id and instance) identifies one object
        let mut sums: BTreeMap<u32, ([f64; 3], u64)> = BTreeMap::new();
        for (p, &l) in scan.xyz.iter().zip(labels) {
            let (raw, inst) = unpack_label(l);
            if inst == 0 || raw_to_train(raw) != Some(CAR) {
                continue;
            }
            let e = sums.entry(l).or_insert(([0.0; 3], 0));
            for (sum, &x) in e.0.iter_mut().zip(p) {
                *sum += x as f64;
            }
            e.1 += 1;
        }
        for (s, n) in sums.values() {
            let c = s.map(|v| v / *n as f64);
            self.cars.push(((c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt(), *n));
        }
    }

    /// Adds the counts of `other` (scans in the order they are merged).
    pub(crate) fn merge(&mut self, other: &ScanStatistics) {
        self.scans += other.scans;
        self.points += other.points;
        self.labeled_scans += other.labeled_scans;
        for (a, b) in [
            (&mut self.range_points, &other.range_points),
            (&mut self.ring_points, &other.ring_points),
            (&mut self.class_points, &other.class_points),
            (&mut self.remission_points, &other.remission_points),
            (&mut self.zero_remission, &other.zero_remission),
        ]
        .into_iter()
        .chain(self.class_remission.iter_mut().zip(&other.class_remission))
        .chain(self.height_spread.iter_mut().zip(&other.height_spread))
        {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self.cars.extend_from_slice(&other.cars);
    }

    /// The statistics of every scan of `cfg`, simulated in memory (nothing written), in parallel; the result
    /// does not depend on the number of threads.
    pub fn of_simulation(cfg: &SynthConfig) -> ScanStatistics {
        let parts: Vec<ScanStatistics> = cfg
            .jobs()
            .par_iter()
            .map(|&(seq, frame)| {
                let (scan, labels) = simulate_scan(scan_seed(cfg.seed, seq, frame), &cfg.scene);
                let mut s = ScanStatistics::new();
                s.add(&scan, Some(&labels));
                s
            })
            .collect();
        let mut total = ScanStatistics::new();
        parts.iter().for_each(|p| total.merge(p));
        total
    }

    /// The statistics of the scans of `sequences` in the SemanticKITTI dataset at `root`, with their labels
    /// where a scan has them. Errors name the file.
    pub fn of_dataset(root: &Path, sequences: &[u32]) -> Result<ScanStatistics> {
        let scans = list_scans(root, sequences)?;
        if scans.is_empty() {
            return Err(SimError::file(root, format!("no scans in sequences {sequences:?}")));
        }
        let parts: Vec<Result<ScanStatistics>> = scans
            .par_iter()
            .map(|r| {
                let scan = read_scan(&r.velodyne)?;
                let labels = if r.labels.is_file() { Some(read_labels(&r.labels, Some(scan.len()))?) } else { None };
                let mut s = ScanStatistics::new();
                s.add(&scan, labels.as_deref());
                Ok(s)
            })
            .collect();
        let mut total = ScanStatistics::new();
        for p in parts {
            total.merge(&p?);
        }
        Ok(total)
    }

    /// Mean points per scan.
    pub fn points_per_scan(&self) -> f64 {
        self.points as f64 / self.scans.max(1) as f64
    }

    /// Fraction of the points in each range bin.
    pub fn range_shares(&self) -> Vec<f64> {
        shares(&self.range_points)
    }

    /// Fraction of the points in each block of `RINGS_PER_ROW` rings, top block first.
    pub fn ring_block_shares(&self) -> Vec<f64> {
        shares(&self.ring_points.chunks(RINGS_PER_ROW).map(|c| c.iter().sum()).collect::<Vec<u64>>())
    }

    /// Fraction of the labeled points per training id.
    pub fn class_shares(&self) -> Vec<f64> {
        shares(&self.class_points)
    }

    /// Per distance band of [`CAR_BANDS`]: (cars, median points per car; 0 when no car).
    pub(crate) fn cars_by_distance(&self) -> Vec<(usize, f64)> {
        (0..CAR_BANDS.len())
            .map(|b| {
                let hi = CAR_BANDS.get(b + 1).copied().unwrap_or(f64::INFINITY);
                let mut n: Vec<u64> =
                    self.cars.iter().filter(|(d, _)| *d >= CAR_BANDS[b] && *d < hi).map(|c| c.1).collect();
                n.sort_unstable();
                (n.len(), median(&n))
            })
            .collect()
    }

    /// Fraction of the points in each tenth of the remission range (0-0.1, .., 0.9-1).
    pub fn remission_shares(&self) -> Vec<f64> {
        shares(&self.remission_points.chunks(REMISSION_BINS / 10).map(|c| c.iter().sum()).collect::<Vec<u64>>())
    }

    /// Fraction of the points from `lo` to `hi` metres (multiples of `RANGE_BIN`) whose remission reads 0.
    pub fn zero_remission_share(&self, lo: f64, hi: f64) -> f64 {
        let bins = (lo / RANGE_BIN) as usize..((hi / RANGE_BIN) as usize).min(RANGE_BINS);
        let zero: u64 = self.zero_remission[bins.clone()].iter().sum();
        zero as f64 / self.range_points[bins].iter().sum::<u64>().max(1) as f64
    }

    /// Median remission of the labeled points of training id `t` (the centre of its bin); `None` without one.
    pub fn class_remission_median(&self, t: usize) -> Option<f64> {
        median_bin(&self.class_remission[t]).map(|b| (b as f64 + 0.5) * REMISSION_BIN)
    }

    /// Median height spread (metres, the centre of its bin) of the ground cells of training id `t`; `None`
    /// without one.
    pub fn height_spread_median(&self, t: usize) -> Option<f64> {
        median_bin(&self.height_spread[t]).map(|b| (b as f64 + 0.5) * SPREAD_BIN)
    }

    /// Car instances per labeled scan.
    pub fn cars_per_scan(&self) -> f64 {
        self.cars.len() as f64 / self.labeled_scans.max(1) as f64
    }
}

/// Index of the elevation nearest to `el` (elevations sorted top first).
fn nearest_ring(elevations: &[f64], el: f64) -> usize {
    let i = elevations.partition_point(|&e| e > el);
    match i {
        0 => 0,
        i if i == elevations.len() => i - 1,
        i if (elevations[i - 1] - el) < (el - elevations[i]) => i - 1,
        i => i,
    }
}

/// The bin holding the median of histogram `h`; `None` when it is empty.
fn median_bin(h: &[u64]) -> Option<usize> {
    let total: u64 = h.iter().sum();
    let mut seen = 0;
    h.iter().position(|&n| {
        seen += n;
        total > 0 && 2 * seen >= total
    })
}

fn remission_bin(rem: f32) -> usize {
    ((rem.max(0.0) as f64 / REMISSION_BIN) as usize).min(REMISSION_BINS - 1)
}

fn shares(counts: &[u64]) -> Vec<f64> {
    let total = counts.iter().sum::<u64>().max(1) as f64;
    counts.iter().map(|&c| c as f64 / total).collect()
}

fn median(sorted: &[u64]) -> f64 {
    match sorted.len() {
        0 => 0.0,
        n if n % 2 == 1 => sorted[n / 2] as f64,
        n => (sorted[n / 2 - 1] + sorted[n / 2]) as f64 / 2.0,
    }
}

/// Total variation distance between two share vectors (half the L1 distance: 0 same, 1 disjoint).
pub fn total_variation(a: &[f64], b: &[f64]) -> f64 {
    0.5 * a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>()
}

/// The statistics as a text table: one column per named set (e.g. synthetic and real).
pub fn comparison_table(sets: &[(&str, &ScanStatistics)]) -> String {
    let mut out = String::new();
    let head = |out: &mut String, title: &str| {
        out.push_str(&format!("{title:<22}"));
        for (name, _) in sets {
            out.push_str(&format!(" {name:>16}"));
        }
        out.push('\n');
    };
    let row = |out: &mut String, label: &str, cells: &dyn Fn(&ScanStatistics) -> String| {
        out.push_str(&format!("{label:<22}"));
        for (_, s) in sets {
            out.push_str(&format!(" {:>16}", cells(s)));
        }
        out.push('\n');
    };
    head(&mut out, "scans");
    row(&mut out, "scans (labeled)", &|s| format!("{} ({})", s.scans, s.labeled_scans));
    row(&mut out, "points per scan", &|s| format!("{:.0}", s.points_per_scan()));
    out.push('\n');
    head(&mut out, "range (m): points");
    for b in 0..RANGE_BINS {
        let label = if b + 1 == RANGE_BINS {
            format!("{:.0}+", b as f64 * RANGE_BIN)
        } else {
            format!("{:.0}-{:.0}", b as f64 * RANGE_BIN, (b + 1) as f64 * RANGE_BIN)
        };
        row(&mut out, &label, &|s| format!("{:.2}%", 100.0 * s.range_shares()[b]));
    }
    out.push('\n');
    head(&mut out, "rings: points");
    let rows = sets.first().map_or(0, |s| s.1.ring_block_shares().len());
    for r in 0..rows {
        let label = format!("{}-{}", r * RINGS_PER_ROW, (r + 1) * RINGS_PER_ROW - 1);
        row(&mut out, &label, &|s| format!("{:.2}%", 100.0 * s.ring_block_shares()[r]));
    }
    out.push('\n');
    head(&mut out, "car at (m): n, median");
    row(&mut out, "cars per scan", &|s| format!("{:.1}", s.cars_per_scan()));
    for (b, lo) in CAR_BANDS.iter().enumerate() {
        let label = CAR_BANDS.get(b + 1).map_or(format!("{lo:.0}+"), |hi| format!("{lo:.0}-{hi:.0}"));
        row(&mut out, &label, &|s| {
            let (n, m) = s.cars_by_distance()[b];
            format!("{n}, {m:.0}")
        });
    }
    out.push('\n');
    head(&mut out, "class: points");
    for (t, name) in CLASS_NAMES.iter().enumerate() {
        row(&mut out, name, &|s| format!("{:.2}%", 100.0 * s.class_shares()[t]));
    }
    out.push('\n');
    head(&mut out, "remission: points");
    for r in 0..10 {
        let label = format!("{:.1}-{:.1}", r as f64 * 0.1, (r + 1) as f64 * 0.1);
        row(&mut out, &label, &|s| format!("{:.2}%", 100.0 * s.remission_shares()[r]));
    }
    out.push('\n');
    head(&mut out, "remission 0 at (m)");
    for (lo, hi) in [(0.0, 10.0), (10.0, 30.0), (30.0, 50.0), (50.0, 80.0)] {
        row(&mut out, &format!("{lo:.0}-{hi:.0}"), &|s| format!("{:.1}%", 100.0 * s.zero_remission_share(lo, hi)));
    }
    out.push('\n');
    head(&mut out, "class: median remission");
    for (t, name) in CLASS_NAMES.iter().enumerate().skip(1) {
        row(&mut out, name, &|s| s.class_remission_median(t).map_or("-".into(), |m| format!("{m:.2}")));
    }
    out.push('\n');
    head(&mut out, "ground: height spread");
    for name in ["road", "parking", "sidewalk", "terrain"] {
        let t = CLASS_NAMES.iter().position(|n| *n == name).unwrap_or(0);
        row(&mut out, name, &|s| s.height_spread_median(t).map_or("-".into(), |m| format!("{:.1} cm", 100.0 * m)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use kitti::pack_label;

    #[test]
    fn counts_rings_ranges_and_cars() {
        let e = SensorConfig::default().elevations();
        assert_eq!(nearest_ring(&e, 1.0), 0);
        assert_eq!(nearest_ring(&e, -1.0), 63);
        assert_eq!(nearest_ring(&e, e[10] + 1e-4), 10);
        assert_eq!(nearest_ring(&e, e[10] - 1e-4), 10);
        // two points of one car at 10 m, one road point at 3 m on the bottom ring, one unlabeled at 100 m
        let scan = Scan {
            xyz: vec![[10.0, 0.0, 0.0], [10.0, 0.2, 0.0], [3.0, 0.0, -1.73], [100.0, 0.0, 0.0]],
            remission: vec![0.0, 0.31, 0.25, 0.5],
        };
        let labels = [pack_label(10, 1), pack_label(10, 1), pack_label(40, 0), 0];
        let mut s = ScanStatistics::new();
        s.add(&scan, Some(&labels));
        s.add(&scan, None);
        assert_eq!((s.scans, s.labeled_scans, s.points), (2, 1, 8));
        assert_eq!(s.range_points[2], 4);
        assert_eq!(s.range_points[0], 2);
        assert_eq!(s.range_points[RANGE_BINS - 1], 2);
        assert_eq!(s.cars.len(), 1);
        assert!((s.cars[0].0 - 10.0005).abs() < 1e-3 && s.cars[0].1 == 2);
        assert_eq!(s.cars_by_distance()[1], (1, 2.0));
        assert_eq!(s.class_points[1], 2);
        assert_eq!(s.class_points[9], 1);
        assert_eq!(s.remission_points[0], 2);
        assert_eq!(s.remission_points[12], 2);
        assert_eq!(s.zero_remission[2], 2);
        assert!((s.zero_remission_share(10.0, 15.0) - 0.5).abs() < 1e-12);
        assert_eq!(s.class_remission[1][0] + s.class_remission[1][15], 2);
        assert_eq!(s.class_remission_median(9), Some(0.25)); // road: one point in the 0.24-0.26 bin
        assert_eq!(s.class_remission_median(2), None);
        let ring_of_road = nearest_ring(&e, (-1.73f64).atan2(3.0));
        assert_eq!(s.ring_points[ring_of_road], 2);
        assert!((total_variation(&[0.5, 0.5], &[1.0, 0.0]) - 0.5).abs() < 1e-12);
        let table = comparison_table(&[("a", &s), ("b", &s)]);
        assert!(table.contains("points per scan") && table.contains("car"), "{table}");
    }
}

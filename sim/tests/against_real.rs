//! The simulator's scan statistics next to those of the real sample scans (`PANOSTER_SAMPLE_DATA`, the
//! folder of `shared/data/semantickitti-sample`; ignored without it): prints both side by side and asserts
//! that they stay close.
//!
//! The real side is 6 scans (3 labeled, 42 cars) of one residential street, so the bounds are loose, set to
//! catch the gaps this simulator had and fixed (docs/simulator.md): opaque box cars had 1.8x the real
//! points per car at 20-40 m, now within 1.5x either way; every ground class read 0.23-0.24 remission where
//! the real road reads 0.25 and sidewalk 0.31; without the recording car's shadow the lowest rings had 2.2x
//! the real share of points.

use kitti::CLASS_NAMES;
use sim::stats::{comparison_table, total_variation};
use sim::{ScanStatistics, SynthConfig};

/// Median points per car whose centroid is in [lo, hi) metres from the sensor.
fn median_car_points(s: &ScanStatistics, lo: f64, hi: f64) -> f64 {
    let mut n: Vec<u64> = s.cars.iter().filter(|(d, _)| *d >= lo && *d < hi).map(|c| c.1).collect();
    n.sort_unstable();
    assert!(!n.is_empty(), "no car between {lo} and {hi} m");
    n[n.len() / 2] as f64
}

#[test]
#[ignore = "needs PANOSTER_SAMPLE_DATA (the real sample scans; .ci/run sets it)"]
fn synthetic_statistics_stay_near_the_real_ones() {
    let root = std::env::var("PANOSTER_SAMPLE_DATA").expect("set PANOSTER_SAMPLE_DATA to the real sample scans");
    let real = ScanStatistics::of_dataset(std::path::Path::new(&root), &[0]).unwrap();
    assert_eq!((real.scans, real.labeled_scans), (6, 3), "the sample has 6 scans, 3 labeled");
    let synth = ScanStatistics::of_simulation(&SynthConfig::default());
    println!("{}", comparison_table(&[("synthetic", &synth), ("real", &real)]));

    // the same sensor: points per scan within 15%
    let ratio = synth.points_per_scan() / real.points_per_scan();
    assert!((0.85..1.15).contains(&ratio), "points per scan: synthetic / real = {ratio:.3}");
    // how the points spread over range and over the rings (total variation distance, 0 = same, 1 = disjoint);
    // the near field (the real scans' lowest rings are partly blocked) is most of what remains
    let range_tv = total_variation(&synth.range_shares(), &real.range_shares());
    assert!(range_tv < 0.2, "range histogram: total variation {range_tv:.3}");
    let ring_tv = total_variation(&synth.ring_block_shares(), &real.ring_block_shares());
    assert!(ring_tv < 0.15, "points per ring block: total variation {ring_tv:.3}");
    // the recording car's shadow: without it the lowest ring block had 2.2x the real
    // share of points and the first 5 m 3.2x; now within 1.5x and 2.5x
    let (synth_range, real_range) = (synth.range_shares(), real.range_shares());
    let near = synth_range[0] / real_range[0];
    assert!(near < 2.5, "points within 5 m: synthetic / real = {near:.2}");
    let (synth_rings, real_rings) = (synth.ring_block_shares(), real.ring_block_shares());
    let lowest = synth_rings[synth_rings.len() - 1] / real_rings[real_rings.len() - 1];
    assert!((1.0 / 1.5..1.5).contains(&lowest), "points on the lowest 8 rings: synthetic / real = {lowest:.2}");
    // cars: as many per scan (within 2x) and as many points on a car at 20-40 m (within 1.5x)
    let cars = synth.cars_per_scan() / real.cars_per_scan();
    assert!((0.5..2.0).contains(&cars), "cars per scan: synthetic / real = {cars:.2}");
    let car_points = median_car_points(&synth, 20.0, 40.0) / median_car_points(&real, 20.0, 40.0);
    assert!((1.0 / 1.5..1.5).contains(&car_points), "points per car at 20-40 m: synthetic / real = {car_points:.2}");
    // the big classes of the real street are big in the simulator too (within a factor of 3)
    let (rs, ss) = (real.class_shares(), synth.class_shares());
    for name in ["road", "sidewalk", "building", "vegetation", "car"] {
        let k = CLASS_NAMES.iter().position(|n| *n == name).unwrap();
        assert!(ss[k] > rs[k] / 3.0 && ss[k] < rs[k] * 3.0, "{name}: real {:.3} synthetic {:.3}", rs[k], ss[k]);
    }
    // remission: the readings spread as the real ones, read 0 as often near and far,
    // and each big class reads near its real median, asphalt darker than the sidewalk's concrete
    let rem_tv = total_variation(&synth.remission_shares(), &real.remission_shares());
    assert!(rem_tv < 0.2, "remission histogram: total variation {rem_tv:.3}");
    for (lo, hi) in [(0.0, 30.0), (30.0, 50.0)] {
        let z = synth.zero_remission_share(lo, hi) / real.zero_remission_share(lo, hi);
        assert!((0.5..2.0).contains(&z), "remission 0 at {lo}-{hi} m: synthetic / real = {z:.2}");
    }
    let median = |s: &ScanStatistics, name: &str| {
        let k = CLASS_NAMES.iter().position(|n| *n == name).unwrap();
        s.class_remission_median(k).unwrap_or_else(|| panic!("no {name} points"))
    };
    for name in ["road", "sidewalk", "building", "vegetation", "car"] {
        let (r, s) = (median(&real, name), median(&synth, name));
        assert!((r - s).abs() <= 0.081, "{name}: median remission real {r:.2} synthetic {s:.2}");
    }
    assert!(median(&synth, "road") < median(&synth, "sidewalk"), "road reads darker than sidewalk");
    // ground texture: real terrain's heights spread 3.4 cm in 0.5 m cells, road's and
    // sidewalk's 0.7-0.8 cm; before, every simulated ground class spread 0.2-0.3 cm
    let spread = |s: &ScanStatistics, name: &str| {
        let k = CLASS_NAMES.iter().position(|n| *n == name).unwrap();
        s.height_spread_median(k).unwrap_or_else(|| panic!("no {name} cells"))
    };
    for name in ["road", "sidewalk", "terrain"] {
        let ratio = spread(&synth, name) / spread(&real, name);
        assert!((0.5..2.0).contains(&ratio), "{name}: height spread synthetic / real = {ratio:.2}");
    }
    assert!(spread(&synth, "terrain") > 3.0 * spread(&synth, "road"), "grass is rougher than asphalt");
}

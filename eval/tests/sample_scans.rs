//! The real SemanticKITTI sample scans (`PANOSTER_SAMPLE_DATA`): read, mapped to training ids and scored
//! against themselves.

use kitti::{list_scans, raw_lut, read_labels, read_scan, unpack_label, CLASS_NAMES};
use std::path::{Path, PathBuf};

/// The sample folder from `PANOSTER_SAMPLE_DATA` (relative paths also tried from the workspace root).
fn sample_dir() -> PathBuf {
    let v = std::env::var_os("PANOSTER_SAMPLE_DATA").expect("set PANOSTER_SAMPLE_DATA to the real sample scans");
    let p = PathBuf::from(v);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let found = [p.clone(), root.join(&p)].into_iter().find(|c| c.is_dir());
    found.unwrap_or_else(|| panic!("PANOSTER_SAMPLE_DATA={} is not a folder", p.display()))
}

#[test]
#[ignore = "needs PANOSTER_SAMPLE_DATA (the real sample scans; .ci/run sets it)"]
fn reads_the_real_sample_scans() {
    let dir = sample_dir();
    let scans = list_scans(&dir, &[0]).unwrap();
    let want_points = [124668, 124605, 124478, 124167, 123969, 123924];
    assert_eq!(scans.len(), want_points.len());
    let mut labeled = 0;
    for (s, &n) in scans.iter().zip(&want_points) {
        let scan = read_scan(&s.velodyne).unwrap();
        assert_eq!(scan.len(), n, "{}", s.velodyne.display());
        // Points within the sensor's range, remission in [0, 1].
        assert!(scan.xyz.iter().all(|p| p.iter().all(|v| v.abs() < 200.0)));
        assert!(scan.remission.iter().all(|r| (0.0..=1.0).contains(r)));
        if !s.labels.exists() {
            continue;
        }
        labeled += 1;
        let labels = read_labels(&s.labels, Some(scan.len())).unwrap();
        let t = raw_lut().train_ids(&labels);
        assert_eq!(t.unknown, 0, "{}", s.labels.display());
        let mut hist = [0usize; 20];
        for &c in &t.ids {
            hist[c as usize] += 1;
        }
        let present: Vec<&str> = (1..20).filter(|&c| hist[c] > 0).map(|c| CLASS_NAMES[c]).collect();
        eprintln!("{}: {present:?} {hist:?}", s.labels.display());
        // car, motorcyclist, road, parking, sidewalk, building, fence, vegetation, trunk, terrain, pole,
        // traffic-sign.
        let want: Vec<&str> = [1, 8, 9, 10, 11, 13, 14, 15, 16, 17, 18, 19].map(|c| CLASS_NAMES[c]).to_vec();
        assert_eq!(present, want, "{}", s.labels.display());
        // Scored against itself, every present class is perfect and every absent one is 0.
        let mut e = eval::panoptic::PanopticEval::new(50);
        e.add_scan(&labels, &labels).unwrap();
        for c in e.summary().per_class {
            let v = if want.contains(&c.name) { 1.0 } else { 0.0 };
            assert_eq!((c.pq, c.iou), (v, v), "{}", c.name);
        }
        // Only things carry instance numbers.
        for &lab in &labels {
            let (raw, inst) = unpack_label(lab);
            let train = raw_lut().train_of_label(raw as u32);
            assert!(inst == 0 || (1..=8).contains(&train), "raw {raw} has instance {inst}");
        }
        assert!(hist[9] > hist[1] && hist[1] > 0, "road outnumbers cars");
    }
    assert_eq!(labeled, 3);
}

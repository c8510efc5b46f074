//! The dataset driver on tiny SemanticKITTI trees written to a temporary folder: pairing by name, errors
//! that name both files, separate prediction roots, and results independent of the thread count.

use eval::panoptic::{evaluate_dataset, evaluate_pairs, pair_files, PanopticEval};
use kitti::{pack_label as l, write_labels, write_scan, Scan, TempDir};
use std::path::{Path, PathBuf};

fn seq_dir(root: &Path, seq: u32) -> PathBuf {
    root.join("sequences").join(format!("{seq:02}"))
}

/// A deterministic little scan `k` of `n` points: road, a car or two, some unlabeled points.
fn labels_of(k: usize, n: usize) -> (Vec<u32>, Vec<u32>) {
    let mut gt = Vec::with_capacity(n);
    let mut pred = Vec::with_capacity(n);
    for i in 0..n {
        let g = match (i + 7 * k) % 10 {
            0..=4 => l(40, 0),
            5 | 6 => l(10, 1 + (k % 3) as u16),
            7 => l(10, 9),
            8 => l(0, 0),
            _ => l(60, 0),
        };
        // The prediction is right most of the time, with k-dependent mistakes.
        let p = if (i * 31 + k * 17).is_multiple_of(13) {
            l(48, 0)
        } else if g == l(60, 0) {
            l(40, 0)
        } else if g == l(0, 0) {
            l(10, 4)
        } else {
            g
        };
        gt.push(g);
        pred.push(p);
    }
    (gt, pred)
}

/// Writes `scans` scans into sequence `seq`: velodyne, labels, and predictions under `pred_root`.
fn write_dataset(root: &Path, pred_root: &Path, seq: u32, scans: usize) -> Vec<(Vec<u32>, Vec<u32>)> {
    let mut all = Vec::new();
    for k in 0..scans {
        let n = 200 + 37 * k;
        let (gt, pred) = labels_of(k, n);
        let scan = Scan { xyz: vec![[1.0, 2.0, 3.0]; n], remission: vec![0.5; n] };
        write_scan(seq_dir(root, seq).join("velodyne").join(format!("{k:06}.bin")), &scan).unwrap();
        write_labels(seq_dir(root, seq).join("labels").join(format!("{k:06}.label")), &gt).unwrap();
        write_labels(seq_dir(pred_root, seq).join("predictions").join(format!("{k:06}.label")), &pred).unwrap();
        all.push((gt, pred));
    }
    all
}

#[test]
fn scores_a_dataset_like_the_accumulator_and_independently_of_threads() {
    let dir = TempDir::new("eval-driver").unwrap();
    let scans = write_dataset(&dir, &dir, 8, 12);
    let mut want = PanopticEval::new(50);
    for (g, p) in &scans {
        want.add_scan(g, p).unwrap();
    }
    let got = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap();
    assert_eq!(got, want);
    assert_eq!(got.scans(), 12);
    let pairs = pair_files(&dir, None, &[8]).unwrap().pairs;
    let mut results = Vec::new();
    for threads in [1, 2, 5] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        results.push(pool.install(|| evaluate_pairs(&pairs, 50, &|| {}).unwrap()));
    }
    assert!(results.iter().all(|r| *r == got));
    let counted = std::sync::atomic::AtomicUsize::new(0);
    evaluate_pairs(&pairs, 50, &|| {
        counted.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(counted.into_inner(), 12);
}

#[test]
fn predictions_may_live_under_their_own_root() {
    let dir = TempDir::new("eval-predroot").unwrap();
    let data = dir.join("data");
    let preds = dir.join("preds");
    let scans = write_dataset(&data, &preds, 8, 3);
    let got = evaluate_dataset(&data, Some(&preds), &[8], 50, &|| {}).unwrap();
    let mut want = PanopticEval::new(50);
    for (g, p) in &scans {
        want.add_scan(g, p).unwrap();
    }
    assert_eq!(got, want);
    // Without --predictions it looks beside labels/, where there are none.
    let err = evaluate_dataset(&data, None, &[8], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("predictions") && err.contains("labels"), "{err}");
}

#[test]
fn a_missing_or_extra_file_is_an_error_naming_both() {
    let dir = TempDir::new("eval-missing").unwrap();
    write_dataset(&dir, &dir, 8, 3);
    let pred = seq_dir(&dir, 8).join("predictions").join("000001.label");
    std::fs::remove_file(&pred).unwrap();
    let err = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("predictions/000001.label"), "{err}");
    assert!(err.contains("labels/000001.label"), "{err}");
    // A prediction whose gt is missing is an error too (the official script would mis-pair them).
    write_labels(&pred, &[l(40, 0)]).unwrap();
    write_labels(seq_dir(&dir, 8).join("predictions").join("000009.label"), &[1]).unwrap();
    let err = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("000009.label") && err.contains("without ground truth"), "{err}");
    // A prediction of a scan that has no labels (as `panoster infer` writes for the unlabeled scans of a
    // split) is left out and listed, not an error.
    std::fs::remove_file(seq_dir(&dir, 8).join("predictions").join("000009.label")).unwrap();
    write_labels(&pred, &[l(40, 0); 237]).unwrap(); // back to scan 1's point count (200 + 37)
    let scan = Scan { xyz: vec![[1.0, 2.0, 3.0]; 5], remission: vec![0.5; 5] };
    write_scan(seq_dir(&dir, 8).join("velodyne").join("000007.bin"), &scan).unwrap();
    let unlabeled = seq_dir(&dir, 8).join("predictions").join("000007.label");
    write_labels(&unlabeled, &[l(40, 0); 5]).unwrap();
    let pairing = pair_files(&dir, None, &[8]).unwrap();
    assert_eq!(pairing.pairs.len(), 3);
    assert_eq!(pairing.unlabeled, vec![unlabeled]);
    assert_eq!(evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap().scans(), 3);
    // A sequence of the split that is not there.
    let err = evaluate_dataset(&dir, None, &[9], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("sequences/09/labels"), "{err}");
}

#[test]
fn a_point_count_mismatch_is_an_error_naming_both() {
    let dir = TempDir::new("eval-mismatch").unwrap();
    write_dataset(&dir, &dir, 8, 3);
    let pred = seq_dir(&dir, 8).join("predictions").join("000002.label");
    write_labels(&pred, &[l(40, 0); 10]).unwrap();
    let err = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("predictions/000002.label") && err.contains("labels/000002.label"), "{err}");
    assert!(err.contains("10 labels"), "{err}");
    // gt labels that disagree with the scan's point count.
    let (gt, p) = labels_of(2, 50);
    write_labels(&pred, &p).unwrap();
    write_labels(seq_dir(&dir, 8).join("labels").join("000002.label"), &gt).unwrap();
    let err = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("velodyne/000002.bin") && err.contains("labels/000002.label"), "{err}");
    // A truncated label file.
    std::fs::write(&pred, [0u8; 7]).unwrap();
    let err = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap_err().to_string();
    assert!(err.contains("predictions/000002.label") && err.contains("multiple of 4"), "{err}");
}

#[test]
fn empty_scans_are_scored_as_nothing() {
    let dir = TempDir::new("eval-empty").unwrap();
    let scans = write_dataset(&dir, &dir, 8, 2);
    write_scan(seq_dir(&dir, 8).join("velodyne").join("000005.bin"), &Scan::default()).unwrap();
    write_labels(seq_dir(&dir, 8).join("labels").join("000005.label"), &[]).unwrap();
    write_labels(seq_dir(&dir, 8).join("predictions").join("000005.label"), &[]).unwrap();
    let got = evaluate_dataset(&dir, None, &[8], 50, &|| {}).unwrap();
    let mut want = PanopticEval::new(50);
    for (g, p) in &scans {
        want.add_scan(g, p).unwrap();
    }
    assert_eq!(got.summary().per_class, want.summary().per_class);
    assert_eq!(got.scans(), 3);
}

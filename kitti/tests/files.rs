//! The SemanticKITTI readers and writers on broken files and random bytes.

use kitti::{
    list_scans, pack_label, raw_lut, read_labels, read_scan, unknown_ids_warning, write_atomic, write_labels,
    write_scan, Scan, TempDir,
};
use std::path::Path;

fn bin_bytes(points: &[[f32; 4]]) -> Vec<u8> {
    points.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn scan_and_labels_round_trip() {
    let dir = TempDir::new("kitti-roundtrip").unwrap();
    let scan = Scan { xyz: vec![[1.0, -2.5, 0.25], [40.0, 3.0, -1.7]], remission: vec![0.1, 0.9] };
    let bin = dir.join("sequences/08/velodyne/000000.bin");
    write_scan(&bin, &scan).unwrap();
    assert_eq!(read_scan(&bin).unwrap(), scan);
    let labels = vec![pack_label(10, 3), pack_label(40, 0)];
    let lab = dir.join("sequences/08/labels/000000.label");
    write_labels(&lab, &labels).unwrap();
    assert_eq!(read_labels(&lab, Some(2)).unwrap(), labels);
    // Overwriting is atomic and leaves no temporary file behind.
    write_labels(&lab, &labels[..1]).unwrap();
    assert_eq!(read_labels(&lab, None).unwrap(), labels[..1]);
    let names: Vec<_> = std::fs::read_dir(lab.parent().unwrap()).unwrap().collect();
    assert_eq!(names.len(), 1);
    let listed = list_scans(&dir, &[8]).unwrap();
    assert_eq!(listed.len(), 1);
    assert_eq!(listed[0].labels, lab);
}

#[test]
fn a_bin_whose_size_is_not_a_multiple_of_16_is_an_error() {
    let dir = TempDir::new("kitti-bin16").unwrap();
    let p = dir.join("000000.bin");
    let mut bytes = bin_bytes(&[[1.0, 2.0, 3.0, 0.5]; 3]);
    bytes.truncate(47);
    std::fs::write(&p, &bytes).unwrap();
    let err = read_scan(&p).unwrap_err().to_string();
    assert!(err.contains("000000.bin") && err.contains("47 bytes") && err.contains("multiple of 16"), "{err}");
}

#[test]
fn a_label_count_that_differs_from_the_scan_is_an_error() {
    let dir = TempDir::new("kitti-count").unwrap();
    let p = dir.join("000000.label");
    write_labels(&p, &[1, 2, 3]).unwrap();
    let err = read_labels(&p, Some(4)).unwrap_err().to_string();
    assert!(err.contains("000000.label") && err.contains("3 labels") && err.contains("4 points"), "{err}");
    std::fs::write(&p, [0u8; 6]).unwrap();
    let err = read_labels(&p, None).unwrap_err().to_string();
    assert!(err.contains("multiple of 4"), "{err}");
}

#[test]
fn non_finite_coordinates_are_an_error() {
    // We refuse rather than drop: dropping points would silently misalign the label file.
    let dir = TempDir::new("kitti-nan").unwrap();
    let p = dir.join("000000.bin");
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        std::fs::write(&p, bin_bytes(&[[1.0, 2.0, 3.0, 0.5], [1.0, bad, 3.0, 0.5]])).unwrap();
        let err = read_scan(&p).unwrap_err().to_string();
        assert!(err.contains("000000.bin") && err.contains("point 1") && err.contains("non-finite"), "{err}");
    }
    // A non-finite remission is not a coordinate: it is kept as it is.
    std::fs::write(&p, bin_bytes(&[[1.0, 2.0, 3.0, f32::NAN]])).unwrap();
    assert!(read_scan(&p).unwrap().remission[0].is_nan());
}

#[test]
fn an_empty_scan_is_an_error_and_an_empty_label_file_is_empty() {
    let dir = TempDir::new("kitti-empty").unwrap();
    let p = dir.join("000000.bin");
    std::fs::write(&p, []).unwrap();
    let err = read_scan(&p).unwrap_err().to_string();
    assert!(err.contains("000000.bin") && err.contains("empty"), "{err}");
    let l = dir.join("000000.label");
    write_labels(&l, &[]).unwrap();
    assert!(read_labels(&l, Some(0)).unwrap().is_empty());
}

#[test]
fn a_missing_file_is_an_error_naming_it() {
    let dir = TempDir::new("kitti-missing").unwrap();
    let err = read_labels(dir.join("000042.label"), Some(10)).unwrap_err().to_string();
    assert!(err.contains("000042.label") && err.contains("cannot read"), "{err}");
    let err = read_scan(dir.join("000042.bin")).unwrap_err().to_string();
    assert!(err.contains("000042.bin") && err.contains("cannot read"), "{err}");
    let err = list_scans(&dir, &[8]).unwrap_err().to_string();
    assert!(err.contains("no scans found"), "{err}");
    let err = write_atomic(Path::new("/proc/panoster-cannot/x.label"), b"x").unwrap_err();
    assert!(err.to_string().contains("x.label") || err.to_string().contains("panoster-cannot"));
}

#[test]
fn raw_ids_outside_the_table_are_ignored_and_counted() {
    let dir = TempDir::new("kitti-unknown").unwrap();
    let p = dir.join("000000.label");
    write_labels(&p, &[pack_label(10, 1), pack_label(9, 0), pack_label(359, 2), pack_label(60, 0)]).unwrap();
    let t = raw_lut().train_ids(&read_labels(&p, Some(4)).unwrap());
    assert_eq!(t.ids, vec![1, 0, 0, 9]);
    assert_eq!(t.unknown, 2);
    let w = unknown_ids_warning(t.unknown, &p.display().to_string()).unwrap();
    assert!(w.contains("2 point(s)") && w.contains("000000.label"), "{w}");
}

/// A small deterministic generator for the byte fuzzing below.
fn lcg(state: &mut u64) -> u64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    *state >> 33
}

#[test]
fn random_bytes_never_panic_the_readers() {
    let dir = TempDir::new("kitti-fuzz").unwrap();
    let p = dir.join("000000.bin");
    let mut s = 7u64;
    for round in 0..300 {
        let len = (lcg(&mut s) % 200) as usize;
        let bytes: Vec<u8> = (0..len).map(|_| lcg(&mut s) as u8).collect();
        std::fs::write(&p, &bytes).unwrap();
        match read_scan(&p) {
            Ok(scan) => {
                assert_eq!(scan.len() * 16, len, "round {round}");
                assert!(scan.xyz.iter().flatten().all(|v| v.is_finite()));
            }
            Err(e) => assert!(e.to_string().contains("000000.bin")),
        }
        match read_labels(&p, Some(len / 4)) {
            Ok(l) => {
                assert_eq!(l.len() * 4, len);
                let t = raw_lut().train_ids(&l);
                assert!(t.ids.iter().all(|&c| c < 20));
            }
            Err(e) => assert!(e.to_string().contains("000000.bin")),
        }
    }
}

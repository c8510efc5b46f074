//! A scan without points (a 0-byte `.bin`, as a broken export leaves behind) stops nothing: training skips
//! it with a note, and inference writes it an empty prediction file with a note and goes on with the others.

mod common;

use common::*;
use std::path::Path;

/// A dataset of 3 training and 2 validation scans made by the simulator, plus one scan without points in
/// each split (with its empty label file): 00/000003 and 08/000002.
fn dataset_with_empty_scans(root: &Path) {
    let synth = sim::SynthConfig {
        seed: 5,
        sequences: vec![sim::SequenceSpec { sequence: 0, scans: 3 }, sim::SequenceSpec { sequence: 8, scans: 2 }],
        scene: Default::default(),
    };
    sim::generate_dataset(&synth, root, false).unwrap();
    for (seq, frame) in [(0, 3), (8, 2)] {
        let dir = kitti::sequence_dir(root, seq);
        std::fs::write(dir.join(format!("velodyne/{frame:06}.bin")), b"").unwrap();
        std::fs::write(dir.join(format!("labels/{frame:06}.label")), b"").unwrap();
    }
}

#[test]
fn training_skips_an_empty_scan_and_inference_gives_it_an_empty_prediction() {
    let dir = temp_dir("empty-scan");
    let data = dir.join("data");
    dataset_with_empty_scans(&data);
    let cfg = config(&dir, &[]);
    let run = dir.join("run");
    let o = panoster()
        .args(["train", "--threads", "1", "--quiet", "--steps", "2", "--data"])
        .arg(&data)
        .args(["--config", cfg.to_str().unwrap(), "--out"])
        .arg(&run)
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("training on 3 scans") && t.contains("validating on 2"), "{t}");
    assert!(
        t.contains("note: 1 training scan(s) without points (0-byte scans) are skipped") && t.contains("000003.bin")
    );
    assert!(t.contains("note: 1 validation scan(s) without points") && t.contains("000002.bin"), "{t}");

    let infer = |threads: &str, out: &Path| {
        panoster()
            .args(["infer", "--threads", threads, "--split", "valid", "--checkpoint"])
            .arg(run.join("last.safetensors"))
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let pred = dir.join("pred");
    let o = infer("1", &pred);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("000002.bin: no points (0-byte scan): wrote an empty prediction"), "{t}");
    assert!(t.contains("wrote 3 scans") && t.contains("of them 1 scan(s) without points"), "{t}");
    for s in &kitti::list_scans(&data, &[8]).unwrap() {
        let labels = kitti::read_labels(s.prediction(&pred), None).unwrap();
        let points = std::fs::metadata(&s.velodyne).unwrap().len() / 16;
        assert_eq!(labels.len() as u64, points, "{}: one prediction per point", s.velodyne.display());
    }
    let empty = kitti::list_scans(&data, &[8]).unwrap()[2].prediction(&pred);
    assert_eq!(std::fs::metadata(&empty).unwrap().len(), 0, "{}", empty.display());
    assert!(t.contains("ms per scan: read ") && t.contains(", forward "), "{t}");

    // Two threads predict two scans at a time: the same files, the same note.
    let pred2 = dir.join("pred2");
    let o = infer("2", &pred2);
    let t = text(&o);
    assert!(o.status.success() && t.contains("000002.bin: no points"), "{t}");
    for s in &kitti::list_scans(&data, &[8]).unwrap() {
        let (a, b) = (std::fs::read(s.prediction(&pred)).unwrap(), std::fs::read(s.prediction(&pred2)).unwrap());
        assert!(a == b, "{}: 1 and 2 threads differ", s.velodyne.display());
    }
}

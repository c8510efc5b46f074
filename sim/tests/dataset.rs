//! The synthetic dataset: identical bytes for a seed whatever the thread count, read back by the
//! SemanticKITTI readers, reused when complete, every class present and in plausible shares.

use kitti::{list_scans, read_labels, read_scan, TempDir, CLASS_NAMES};
use sim::{ensure_dataset, generate_dataset, scan_seed, simulate_scan, ScanStatistics, SequenceSpec, SynthConfig};
use std::path::{Path, PathBuf};

fn temp_dir(name: &str) -> TempDir {
    TempDir::new(name).unwrap()
}

fn small_config(seed: u64) -> SynthConfig {
    SynthConfig {
        seed,
        sequences: vec![SequenceSpec { sequence: 3, scans: 2 }, SequenceSpec { sequence: 8, scans: 1 }],
        ..SynthConfig::default()
    }
}

/// All files under `root` with their bytes, sorted by path.
fn tree(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "bin" || x == "label") {
                out.push((p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

#[test]
fn same_seed_same_bytes_with_one_or_two_threads() {
    let (a, b, c) = (temp_dir("det-a"), temp_dir("det-b"), temp_dir("det-c"));
    in_pool(1, || generate_dataset(&small_config(7), &a, false)).unwrap();
    in_pool(2, || generate_dataset(&small_config(7), &b, false)).unwrap();
    in_pool(2, || generate_dataset(&small_config(8), &c, false)).unwrap();
    let (ta, tb, tc) = (tree(&a), tree(&b), tree(&c));
    assert_eq!(ta.len(), 6, "3 scans and 3 label files");
    assert!(ta == tb, "1 and 2 threads gave different files");
    assert!(ta.iter().zip(&tc).all(|(x, y)| x.1 != y.1), "another seed gives other scans");
}

#[test]
fn written_scans_read_back_and_complete_datasets_are_reused() {
    let dir = temp_dir("readback");
    let cfg = small_config(5);
    let summary = generate_dataset(&cfg, &dir, false).unwrap();
    assert_eq!(summary.scans, 3);
    let refs = list_scans(&dir, &[3, 8]).unwrap();
    assert_eq!(refs.len(), 3);
    let mut points = 0;
    for r in &refs {
        let scan = read_scan(&r.velodyne).unwrap();
        let labels = read_labels(&r.labels, Some(scan.len())).unwrap();
        let (want_scan, want_labels) = simulate_scan(scan_seed(5, r.sequence, r.frame), &cfg.scene);
        assert_eq!(scan, want_scan, "{}", r.velodyne.display());
        assert_eq!(labels, want_labels, "{}", r.labels.display());
        assert!(scan.remission.iter().all(|&x| (0.0..1.0).contains(&x)));
        points += scan.len() as u64;
    }
    assert_eq!(points, summary.points);
    // complete and unchanged: reused without writing
    let again = ensure_dataset(&cfg, &dir, false).unwrap();
    assert_eq!((again.seconds, again.points), (0.0, summary.points));
    // fewer scans: remade, and the extra frame is gone
    let fewer = SynthConfig { sequences: vec![SequenceSpec { sequence: 3, scans: 1 }], ..cfg.clone() };
    let s = ensure_dataset(&fewer, &dir, false).unwrap();
    assert!(s.seconds > 0.0);
    assert_eq!(list_scans(&dir, &[3, 8]).unwrap().len(), 1);
    // a folder with scans that no synthetic run made is refused, naming the folder
    std::fs::remove_file(dir.join("synth.json")).unwrap();
    let err = generate_dataset(&cfg, &dir, false).unwrap_err().to_string();
    assert!(err.contains("velodyne") && err.contains("did not make"), "{err}");
    // a file where the dataset folder should be is an error naming it, not a panic
    let file = dir.join("not-a-folder");
    std::fs::write(&file, b"x").unwrap();
    let err = generate_dataset(&cfg, &file, false).unwrap_err().to_string();
    assert!(err.contains("not-a-folder"), "{err}");
}

#[test]
fn default_run_has_every_class_in_plausible_shares() {
    let h = ScanStatistics::of_simulation(&SynthConfig::default()).class_points;
    let total: u64 = h.iter().sum();
    let share = |name: &str| {
        let k = CLASS_NAMES.iter().position(|n| *n == name).unwrap();
        h[k] as f64 / total as f64
    };
    for (k, name) in CLASS_NAMES.iter().enumerate().skip(1) {
        assert!(h[k] > 0, "class {name} never appears in the default run");
    }
    let scans = SynthConfig::default().jobs().len() as f64;
    assert!(total as f64 / scans > 90_000.0 && (total as f64 / scans) < 140_000.0, "{total} points");
    assert!(share("road") > 0.15, "road {}", share("road"));
    assert!(share("building") > 0.05, "building {}", share("building"));
    assert!(share("vegetation") > 0.05, "vegetation {}", share("vegetation"));
    assert!(share("person") < 0.02 && share("person") < share("car") / 5.0, "person {}", share("person"));
    assert!(share("traffic-sign") < 0.01 && share("pole") < 0.02);
}

/// The dataset cache is keyed by `GENERATOR_VERSION` (`synth.json`, and the default run's cache folder name):
/// this pins what the simulator makes for one small scan, so that a change of its output fails here until the
/// version is bumped along with the pinned value.
#[test]
fn simulator_output_is_pinned_to_the_generator_version() {
    let mut cfg = SynthConfig::default();
    cfg.scene.sensor.beams = 16;
    cfg.scene.sensor.columns = 256;
    let mut hash = 0xcbf2_9ce4_8422_2325u64; // FNV-1a over the points' bytes and the labels
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            hash = (hash ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    };
    for seed in [1, 2] {
        let (scan, labels) = simulate_scan(seed, &cfg.scene);
        for (p, r) in scan.xyz.iter().zip(&scan.remission) {
            p.iter().chain([r]).for_each(|v| eat(&v.to_le_bytes()));
        }
        labels.iter().for_each(|l| eat(&l.to_le_bytes()));
    }
    let pinned: (u32, u64) = (5, 6_213_344_953_772_354_237);
    assert_eq!(
        (sim::dataset::GENERATOR_VERSION, hash),
        pinned,
        "the simulator's output changed: bump GENERATOR_VERSION (sim/src/dataset.rs) so that cached \
         datasets are remade, and pin the new (version, hash) here"
    );
}

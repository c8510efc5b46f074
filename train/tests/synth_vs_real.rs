//! The simulator's per-class point shares next to those of the real sample scans (switched on by
//! `PANOSTER_SAMPLE_DATA`, the folder of `shared/data/semantickitti-sample`). Prints both, side by side.

use eval::kitti::{list_scans, read_labels, read_scan, CLASS_NAMES, NUM_TRAIN_IDS};
use train::synth::{class_histogram, simulate_histogram, SynthConfig};

#[test]
fn synthetic_class_shares_are_near_the_real_ones() {
    let Ok(root) = std::env::var("PANOSTER_SAMPLE_DATA") else {
        eprintln!("not run: set PANOSTER_SAMPLE_DATA to the semantickitti-sample folder");
        return;
    };
    let mut real = [0u64; NUM_TRAIN_IDS];
    let scans = list_scans(std::path::Path::new(&root), &[0]).unwrap();
    let mut labeled = 0;
    for r in scans.iter().filter(|r| r.labels.is_file()) {
        let n = read_scan(&r.velodyne).unwrap().len();
        let h = class_histogram(&read_labels(&r.labels, Some(n)).unwrap());
        for (t, v) in real.iter_mut().zip(h) {
            *t += v;
        }
        labeled += 1;
    }
    assert_eq!(labeled, 3, "the sample has 3 labeled scans");
    let synth = simulate_histogram(&SynthConfig::default());
    let (rt, st) = (real.iter().sum::<u64>() as f64, synth.iter().sum::<u64>() as f64);
    println!("{:<14} {:>8} {:>8}", "class", "real", "synth");
    for (k, name) in CLASS_NAMES.iter().enumerate() {
        println!("{name:<14} {:>7.2}% {:>7.2}%", 100.0 * real[k] as f64 / rt, 100.0 * synth[k] as f64 / st);
    }
    // the big classes of the real street are big in the simulator too (within a factor of 3)
    for name in ["road", "sidewalk", "building", "vegetation", "car"] {
        let k = CLASS_NAMES.iter().position(|n| *n == name).unwrap();
        let (r, s) = (real[k] as f64 / rt, synth[k] as f64 / st);
        assert!(s > r / 3.0 && s < r * 3.0, "{name}: real {r:.3} synthetic {s:.3}");
    }
}

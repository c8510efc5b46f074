//! Shared helpers of the `panoster` integration tests: a small synthetic dataset made once per test binary,
//! a fast test configuration, and running the binary.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

pub use kitti::TempDir;

/// A fresh temporary folder for one test, removed when the test passes (kept after a failure, to look at).
pub fn temp_dir(name: &str) -> TempDir {
    TempDir::new(&format!("it-{name}")).unwrap()
}

/// A small synthetic dataset (4 training scans in sequence 00, 2 validation scans in 08), made once.
pub fn dataset() -> &'static Path {
    // Shared by every test of the binary: a static is never dropped, so the folder stays (a few MB per run).
    static DIR: OnceLock<TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = temp_dir("data");
        let cfg = sim::SynthConfig {
            seed: 5,
            sequences: vec![sim::SequenceSpec { sequence: 0, scans: 4 }, sim::SequenceSpec { sequence: 8, scans: 2 }],
            scene: Default::default(),
        };
        sim::generate_dataset(&cfg, &d, false).unwrap();
        d
    })
}

/// The tiny preset cut down for tests (dotted TOML keys): a 20 m crop at a 0.3 m grid (a few thousand
/// points, a fraction of a second per step), checkpoints every 2 steps, no periodic validation.
pub const FAST_CONFIG: [(&str, &str); 5] = [
    ("model.first_dl", "0.3"),
    ("data.crop_radius", "20.0"),
    ("data.calibration_scans", "0"),
    ("run.validate_every", "0"),
    ("run.checkpoint_every", "2"),
];

/// Writes `FAST_CONFIG` with `extra` (key, value) pairs replacing or adding keys into `dir/test.toml`.
pub fn config(dir: &Path, extra: &[(&str, &str)]) -> PathBuf {
    let mut kv: Vec<(String, String)> = FAST_CONFIG.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    for (k, v) in extra {
        match kv.iter_mut().find(|(key, _)| key == k) {
            Some(e) => e.1 = v.to_string(),
            None => kv.push((k.to_string(), v.to_string())),
        }
    }
    let mut text = String::from("preset = \"tiny\"\n");
    for (k, v) in kv {
        text.push_str(&format!("{k} = {v}\n"));
    }
    let p = dir.join("test.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The `panoster` binary built for these tests.
pub fn panoster() -> Command {
    Command::new(env!("CARGO_BIN_EXE_panoster"))
}

/// Runs `panoster train` on the test dataset with `args`; returns the output.
pub fn train(args: &[&str]) -> Output {
    let mut c = panoster();
    c.arg("train").arg("--data").arg(dataset()).args(["--threads", "1", "--quiet"]).args(args);
    c.output().unwrap()
}

/// Stdout and stderr of an output, for assertion messages.
pub fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The training records of a run's metrics log, without their wall times.
pub fn train_losses(run: &Path) -> Vec<(u64, f64, f64, f64, f64, f64)> {
    train::metrics::read_log(&run.join("metrics.jsonl"))
        .unwrap()
        .into_iter()
        .filter_map(|r| match r {
            train::metrics::Record::Train(t) => {
                Some((t.step, t.loss, t.cross_entropy, t.lovasz, t.impurity, t.fragmentation))
            }
            _ => None,
        })
        .collect()
}

/// Checks infer's predictions in `pred` against the test dataset's validation scans (one label per raw
/// point, raw ids from the table, instance 0 on stuff), then scores them with `panoster eval` and checks
/// that the scores equal the final validation the run in `run` wrote to its `scores.json`.
pub fn assert_predictions_score_like_the_run(dir: &Path, pred: &Path, run: &Path) {
    let lut = kitti::raw_lut();
    for s in &kitti::list_scans(dataset(), &[8]).unwrap() {
        let labels = kitti::read_labels(s.prediction(pred), None).unwrap();
        let n = kitti::read_scan(&s.velodyne).unwrap().len();
        assert_eq!(labels.len(), n, "one prediction per raw point");
        assert!(labels.iter().all(|&l| !lut.is_unknown(l)), "raw ids from the label table");
        assert!(labels.iter().all(|&l| kitti::is_thing(lut.train_of_label(l)) || l >> 16 == 0), "stuff has instance 0");
    }
    let json = dir.join("scores.json");
    let o = panoster()
        .args(["eval", "--split", "valid", "--dataset"])
        .arg(dataset())
        .arg("--predictions")
        .arg(pred)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let scored: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let trained: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("scores.json")).unwrap()).unwrap();
    for k in ["pq", "miou", "rq_th", "pq_dagger"] {
        assert_eq!(scored[k], trained[k], "{k}: panoster eval on infer's files vs the run's final validation");
    }
}

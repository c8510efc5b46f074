//! End-to-end tests of PanosterS (`model.arch = "salsanext"`) through the same commands as PanosterK: a run
//! of 2-scan steps resumes bit for bit, `panoster infer` (with and without `--post`) writes one label per
//! raw point that `panoster eval` scores as the run's own final validation, and a broken scan is an error
//! naming its file.

mod common;

use common::*;
use std::path::{Path, PathBuf};

/// A PanosterS small enough for a test: width 2 on 16 x 128 images, steps of 2 scans, checkpoints every
/// 2 steps, no periodic validation.
fn s_config(dir: &Path) -> PathBuf {
    let text = "preset = \"tiny-s\"\n\
                model.base_channels = 2\n\
                model.height = 16\n\
                model.width = 128\n\
                optim.batch_scans = 2\n\
                run.checkpoint_every = 2\n\
                run.validate_every = 0\n";
    let p = dir.join("s.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn infer(checkpoint: &Path, data: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    panoster()
        .args(["infer", "--threads", "1", "--split", "valid"])
        .args(extra)
        .arg("--checkpoint")
        .arg(checkpoint)
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn panoster_s_resumes_bit_for_bit_in_batches() {
    let dir = temp_dir("s-resume");
    let cfg = s_config(&dir);
    let cfg = cfg.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let o = train(&["--config", cfg, "--out", a.to_str().unwrap(), "--steps", "4"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("PanosterS preset 'tiny-s'") && text(&o).contains("4 steps of 2 scan(s)"),
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("with post:"), "the validation reports post-processed figures: {}", text(&o));
    let o = train(&["--config", cfg, "--out", b.to_str().unwrap(), "--steps", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&["--resume", "--out", b.to_str().unwrap(), "--steps", "4"]);
    assert!(o.status.success() && text(&o).contains("resuming from"), "{}", text(&o));
    let (la, lb) = (train_losses(&a), train_losses(&b));
    assert_eq!(la.len(), 4);
    assert_eq!(la, lb, "the resumed run's losses differ from the uninterrupted run's");
    let (ca, cb) = (
        train::checkpoint::load(&a.join("last.safetensors")).unwrap(),
        train::checkpoint::load(&b.join("last.safetensors")).unwrap(),
    );
    assert!(ca.tensors.keys().any(|k| k.starts_with("optim.momentum.sem_head")), "optimiser state saved");
    assert_eq!(ca.tensors, cb.tensors, "the resumed run's checkpoint differs");
    // A PanosterK run cannot start from PanosterS weights.
    let o = train(
        &["--out", dir.join("k").to_str().unwrap(), "--steps", "1", "--init-from"]
            .into_iter()
            .chain([a.join("last.safetensors").to_str().unwrap()])
            .collect::<Vec<_>>(),
    );
    assert!(!o.status.success() && text(&o).contains("panoster-train-s-v1"), "{}", text(&o));
}

#[test]
fn panoster_s_infer_writes_what_eval_scores_as_the_validation() {
    let dir = temp_dir("s-infer");
    let cfg = s_config(&dir);
    let run = dir.join("run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let pred = dir.join("pred");
    let o = infer(&run.join("last.safetensors"), dataset(), &pred, &[]);
    assert!(o.status.success() && text(&o).contains("PanosterS"), "{}", text(&o));
    assert_predictions_score_like_the_run(&dir, &pred, &run);
    let o = infer(&run.join("last.safetensors"), dataset(), &dir.join("pred-post"), &["--post"]);
    assert!(o.status.success() && text(&o).contains("post-processing"), "{}", text(&o));
    // A truncated scan: an error naming the file, no panic.
    let bad = dir.join("bad");
    let velodyne = kitti::sequence_dir(&bad, 8).join("velodyne");
    std::fs::create_dir_all(&velodyne).unwrap();
    std::fs::write(velodyne.join("000000.bin"), [0u8; 10]).unwrap();
    let o = infer(&run.join("last.safetensors"), &bad, &dir.join("pred-bad"), &[]);
    assert!(!o.status.success() && text(&o).contains("000000.bin") && !text(&o).contains("panicked"), "{}", text(&o));
}

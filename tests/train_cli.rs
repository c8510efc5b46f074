//! End-to-end tests of `panoster train` and `panoster infer` on a small synthetic dataset: the loss falls,
//! `--resume` is bit for bit, NaN, Ctrl-C and SIGKILL are handled, predictions are in the official layout
//! and score like the run's own validation.

mod common;

use common::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn steps_done(run: &Path) -> usize {
    train_losses(run).len()
}

/// The learning check: a few dozen steps of the tiny preset on a small synthetic set make the
/// total loss fall clearly (mean of the last 8 steps at most 85% of the first 8's).
#[test]
fn tiny_training_makes_the_loss_fall_clearly() {
    let dir = temp_dir("learns");
    let cfg = config(&dir, &[("run.checkpoint_every", "100")]);
    let run = dir.join("run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "40"]);
    assert!(o.status.success(), "{}", text(&o));
    let losses: Vec<f64> = train_losses(&run).iter().map(|r| r.1).collect();
    assert_eq!(losses.len(), 40);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (first, last) = (mean(&losses[..8]), mean(&losses[32..]));
    eprintln!("total loss: first 8 steps {first:.3}, last 8 steps {last:.3} ({:.0}%)", 100.0 * last / first);
    assert!(last < 0.85 * first, "the loss did not fall clearly: {first:.3} -> {last:.3}");
}

#[test]
fn resume_continues_bit_for_bit() {
    let dir = temp_dir("resume");
    let cfg = config(&dir, &[]);
    let cfg = cfg.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let o = train(&["--config", cfg, "--out", a.to_str().unwrap(), "--steps", "6"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&["--config", cfg, "--out", b.to_str().unwrap(), "--steps", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    // Without --resume an existing run is refused.
    let o = train(&["--config", cfg, "--out", b.to_str().unwrap(), "--steps", "6"]);
    assert!(!o.status.success() && text(&o).contains("--resume"), "{}", text(&o));
    let o = train(&["--resume", "--out", b.to_str().unwrap(), "--steps", "6"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("resuming from"), "{}", text(&o));
    let (la, lb) = (train_losses(&a), train_losses(&b));
    assert_eq!(la.len(), 6);
    assert_eq!(la, lb, "the resumed run's losses differ from the uninterrupted run's");
    let (ca, cb) = (
        train::checkpoint::load(&a.join("last.safetensors")).unwrap(),
        train::checkpoint::load(&b.join("last.safetensors")).unwrap(),
    );
    assert_eq!(ca.tensors.len(), cb.tensors.len());
    for (name, t) in &ca.tensors {
        assert_eq!(Some(t), cb.tensors.get(name), "tensor {name} differs after resuming");
    }
    assert!(ca.tensors.contains_key("encoder.0.kpconv.weights"), "descriptive tensor names");
    assert!(ca.tensors.keys().any(|k| k.starts_with("optim.momentum.")), "optimiser state saved");
    for f in ["config.toml", "dataset_stats.json", "curves.svg", "scores.json", "best.safetensors"] {
        assert!(a.join(f).is_file(), "run folder lacks {f}");
    }
}

#[test]
fn nan_or_infinite_loss_stops_naming_step_and_term() {
    let dir = temp_dir("nan");
    // A learning rate of 1e30 blows the weights up within a few steps.
    let cfg = config(&dir, &[("optim.lr", "1e30"), ("run.checkpoint_every", "1")]);
    let run = dir.join("run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "40"]);
    let t = text(&o);
    assert!(!o.status.success(), "a diverging run must fail:\n{t}");
    assert!(t.contains("loss term '") || t.contains("the gradient of '"), "{t}");
    assert!(
        t.contains("is NaN") || t.contains("is infinite") || t.contains("NaN value") || t.contains("infinite value"),
        "{t}"
    );
    assert!(t.contains("is intact"), "{t}");
    // The failing step is the one after the last logged step, and the checkpoint holds the step before.
    let done = steps_done(&run) as u64;
    assert!(t.contains(&format!("step {} ", done + 1)), "{t}");
    let c = train::checkpoint::load(&run.join("last.safetensors")).unwrap();
    assert_eq!(c.meta("step").unwrap(), done.to_string());
}

#[test]
fn ctrl_c_writes_a_checkpoint_and_exits_cleanly() {
    let dir = temp_dir("sigint");
    let cfg = config(&dir, &[("run.checkpoint_every", "1000")]);
    let run = dir.join("run");
    let child = panoster()
        .args(["train", "--data"])
        .arg(dataset())
        .args(["--threads", "1", "--quiet", "--steps", "500", "--config", cfg.to_str().unwrap(), "--out"])
        .arg(&run)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while steps_done(&run) < 2 {
        assert!(t0.elapsed() < Duration::from_secs(240), "training did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    let st = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "Ctrl-C must exit cleanly:\n{t}");
    assert!(t.contains("interrupted: checkpoint written at step"), "{t}");
    let c = train::checkpoint::load(&run.join("last.safetensors")).unwrap();
    let step: usize = c.meta("step").unwrap().parse().unwrap();
    assert_eq!(step, steps_done(&run), "the checkpoint holds the last logged step");
    assert!(step < 500);
    // And the run continues from there.
    let o = train(&["--resume", "--out", run.to_str().unwrap(), "--steps", &(step + 1).to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(steps_done(&run), step + 1);
}

#[test]
fn sigkill_never_leaves_a_corrupt_checkpoint() {
    let dir = temp_dir("sigkill");
    let cfg = config(&dir, &[("run.checkpoint_every", "1")]);
    let run = dir.join("run");
    let (mut kills, mut mid_write) = (0, 0);
    for round in 0..6 {
        let mut c = panoster();
        c.args(["train", "--data"]).arg(dataset()).args(["--threads", "1", "--quiet", "--steps", "1000"]);
        if round == 0 {
            c.args(["--config", cfg.to_str().unwrap()]);
        } else {
            c.arg("--resume");
        }
        let mut child = c.arg("--out").arg(&run).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        // Kill the moment a temporary checkpoint file appears (a write in progress), or after a while.
        let t0 = Instant::now();
        let target = steps_done(&run) + 2;
        loop {
            let writing = std::fs::read_dir(&run)
                .map(|d| d.filter_map(|e| e.ok()).any(|e| e.file_name().to_string_lossy().contains(".safetensors.tmp")))
                .unwrap_or(false);
            if (writing && steps_done(&run) >= target) || t0.elapsed() > Duration::from_secs(120) {
                mid_write += writing as usize;
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        let ckpt = run.join("last.safetensors");
        let c = train::checkpoint::load(&ckpt).unwrap_or_else(|e| panic!("round {round}: corrupt checkpoint: {e}"));
        let cfg_text = c.meta("config").unwrap();
        let tc = train::config::TrainConfig::from_toml(cfg_text, &ckpt).unwrap();
        train::state::TrainState::<model::PanosterK<f32>>::load(&ckpt, &tc)
            .unwrap_or_else(|e| panic!("round {round}: {e}"));
    }
    assert_eq!(kills, 6);
    eprintln!("{mid_write} of {kills} kills landed while a checkpoint was being written");
    // The run still resumes after all that, and cleans up the temporary files the kills left.
    let done = steps_done(&run);
    let o = train(&["--resume", "--out", run.to_str().unwrap(), "--steps", &(done + 1).to_string()]);
    assert!(o.status.success(), "{}", text(&o));
    let left: Vec<String> = std::fs::read_dir(&run)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn infer_writes_official_predictions_that_score_like_the_validation() {
    let dir = temp_dir("infer");
    let cfg = config(&dir, &[]);
    let run = dir.join("run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "4"]);
    assert!(o.status.success(), "{}", text(&o));
    let pred = dir.join("pred");
    let o = panoster()
        .args(["infer", "--threads", "1", "--split", "valid", "--checkpoint"])
        .arg(run.join("last.safetensors"))
        .arg("--data")
        .arg(dataset())
        .arg("--out")
        .arg(&pred)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("scans/s"), "{}", text(&o));
    assert_predictions_score_like_the_run(&dir, &pred, &run);
    let o = panoster()
        .args(["infer", "--threads", "1", "--post", "--split", "08", "--checkpoint"])
        .arg(run.join("best.safetensors"))
        .arg("--data")
        .arg(dataset())
        .arg("--out")
        .arg(dir.join("pred-post"))
        .output()
        .unwrap();
    assert!(o.status.success() && text(&o).contains("post-processing"), "{}", text(&o));
}

#[test]
fn dry_run_prints_the_parameter_count_and_config() {
    let o = panoster().args(["train", "--dry-run", "--preset", "paper"]).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("parameters: 22562767"), "{t}");
    assert!(t.contains("momentum = 0.98") && t.contains("[optim]"), "{t}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = temp_dir("bad");
    let seq = kitti::sequence_dir(&dir, 0);
    std::fs::create_dir_all(seq.join("velodyne")).unwrap();
    std::fs::create_dir_all(seq.join("labels")).unwrap();
    std::fs::write(seq.join("velodyne/000000.bin"), [0u8; 20]).unwrap();
    std::fs::write(seq.join("labels/000000.label"), [0u8; 4]).unwrap();
    let cfg = config(&dir, &[("data.train_split", "\"00\""), ("data.valid_split", "\"00\"")]);
    let o = panoster()
        .args(["train", "--quiet", "--data"])
        .arg(&dir)
        .args(["--config", cfg.to_str().unwrap(), "--out"])
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("000000.bin") && t.contains("multiple of 16"), "{t}");
    let o = panoster().args(["train", "--config", "/nonexistent.toml", "--dry-run"]).output().unwrap();
    assert!(!o.status.success() && text(&o).contains("/nonexistent.toml"), "{}", text(&o));
}

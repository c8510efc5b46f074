//! Every GEMM kernel level and thread count trains to the same bits: a few steps of PanosterK and of
//! PanosterS at each level this CPU runs (`PANOSTER_CPU`) and at 1 and 2 threads end with the same losses
//! and the same checkpoint tensors. So a run's figures do not depend on the host it ran on.

mod common;

use autograd::linalg::{KernelLevel, CPU_ENV};
use common::*;
use std::path::Path;

/// Trains `steps` steps with `cfg` into `out` at `level` and `threads`; panics with the output on failure.
fn train_at(level: KernelLevel, threads: usize, cfg: &Path, out: &Path, steps: u32) {
    let o = panoster()
        .env(CPU_ENV, level.name())
        .arg("train")
        .arg("--data")
        .arg(dataset())
        .args(["--quiet", "--threads", &threads.to_string(), "--steps", &steps.to_string(), "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{level} at {threads} threads: {}", text(&o));
}

/// Runs `cfg` at every level and at 1 and 2 threads, and checks each run against the portable one.
fn assert_same_bits_everywhere(dir: &Path, cfg: &Path, steps: u32) {
    let reference = dir.join("portable-1");
    train_at(KernelLevel::Portable, 1, cfg, &reference, steps);
    let want_losses = train_losses(&reference);
    assert_eq!(want_losses.len(), steps as usize);
    let want = train::checkpoint::load(&reference.join("last.safetensors")).unwrap();
    for level in KernelLevel::supported() {
        for threads in [1, 2] {
            if level == KernelLevel::Portable && threads == 1 {
                continue;
            }
            let run = dir.join(format!("{level}-{threads}"));
            train_at(level, threads, cfg, &run, steps);
            assert_eq!(train_losses(&run), want_losses, "{level} at {threads} threads: the losses differ");
            let got = train::checkpoint::load(&run.join("last.safetensors")).unwrap();
            assert_eq!(got.tensors.len(), want.tensors.len());
            for (name, t) in &want.tensors {
                assert_eq!(Some(t), got.tensors.get(name), "{level} at {threads} threads: tensor {name} differs");
            }
        }
    }
}

#[test]
fn panoster_k_trains_to_the_same_bits_at_every_kernel_level_and_thread_count() {
    let dir = temp_dir("levels-k");
    let cfg = config(&dir, &[]);
    assert_same_bits_everywhere(&dir, &cfg, 3);
}

#[test]
fn panoster_s_trains_to_the_same_bits_at_every_kernel_level_and_thread_count() {
    let dir = temp_dir("levels-s");
    let cfg = dir.join("s.toml");
    let text = "preset = \"tiny-s\"\n\
                model.base_channels = 4\n\
                model.height = 16\n\
                model.width = 128\n\
                run.checkpoint_every = 2\n\
                run.validate_every = 0\n";
    std::fs::write(&cfg, text).unwrap();
    assert_same_bits_everywhere(&dir, &cfg, 3);
}

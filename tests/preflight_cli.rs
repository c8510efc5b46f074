//! The checks `panoster` makes before any work: a run that cannot fit in memory is refused with the
//! estimate and the memory available, a batch larger than the training split is refused and a large batch
//! does not grow the memory, one run per folder, `--threads` within a multiple of the cores, and progress
//! lines when stdout is not a terminal.

mod common;

use common::*;
use std::process::Stdio;
use std::time::{Duration, Instant};

#[test]
fn a_model_too_large_for_the_memory_is_refused_before_any_allocation() {
    let dir = temp_dir("huge-model");
    let cfg = config(&dir, &[("model.first_features", "1000000")]);
    let run = dir.join("run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "1"]);
    let t = text(&o);
    // A refusal (exit 1), not an allocation abort (134) or the OOM killer (137).
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("this model (") && t.contains("for the weights alone"), "{t}");
    assert!(t.contains("needs about") && t.contains("available (") && t.contains("--skip-memory-check"), "{t}");
    assert!(!run.join("run.lock").exists(), "refused before the run folder was taken");
    // The dry run prints the estimate and says the run would be refused, without building the network.
    let o = panoster().args(["train", "--dry-run", "--config", cfg.to_str().unwrap()]).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("memory estimate of a step") && t.contains("this run would be refused"), "{t}");
}

#[test]
fn the_dry_run_and_the_run_print_the_memory_estimate() {
    let o = panoster().args(["train", "--dry-run", "--preset", "paper-s"]).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    for part in [
        "memory estimate of a step",
        "parameters:",
        "gradients",
        "optimiser state",
        "tape of one scan at 131072 pixels",
        "data.prefetch = 2",
    ] {
        assert!(t.contains(part), "{part}: {t}");
    }
    let dir = temp_dir("estimate");
    let cfg = config(&dir, &[]);
    let o = panoster()
        .args(["train", "--threads", "1", "--steps", "1", "--data"])
        .arg(dataset())
        .args(["--config", cfg.to_str().unwrap(), "--out"])
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("memory: about") && t.contains("per step") && t.contains("available"), "{t}");
    // stdout is a pipe here: the final validation prints its progress as lines, with the rate and ETA.
    assert!(t.contains("validating: 1/2 scans") && t.contains("validating: 2/2 scans"), "{t}");
    assert!(t.contains("scans/s, ETA"), "{t}");
}

#[test]
fn a_batch_larger_than_the_training_split_is_refused_before_training() {
    let dir = temp_dir("batch-over-split");
    let cfg = config(&dir, &[]);
    let run = dir.join("run");
    let t0 = Instant::now();
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--batch-scans", "100000"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("optim.batch_scans = 100000 is more than the 4 scans of the training split 'train'"), "{t}");
    assert!(t.contains("at most 4"), "{t}");
    assert!(t0.elapsed() < Duration::from_secs(60), "refused at once, not after a step of 100000 scans");
    assert!(!run.exists(), "nothing written, and the folder the refused run made is gone");
    // A batch of the whole split is a run like any other.
    let o = train(&[
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--steps",
        "1",
        "--batch-scans",
        "4",
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn a_large_batch_trains_one_scan_at_a_time() {
    // 24 scans per step: before, all 24 samples were prepared and held at once.
    let dir = temp_dir("big-batch");
    let data = dir.join("data");
    let synth = sim::SynthConfig {
        seed: 5,
        sequences: vec![sim::SequenceSpec { sequence: 0, scans: 24 }, sim::SequenceSpec { sequence: 8, scans: 1 }],
        scene: Default::default(),
    };
    sim::generate_dataset(&synth, &data, false).unwrap();
    let cfg = config(&dir, &[]);
    let peak = |batch: &str, run: &str| {
        // Reaped by the wait4 below, which also gives its peak RSS.
        #[allow(clippy::zombie_processes)]
        let mut child = panoster()
            .args(["train", "--threads", "1", "--quiet", "--steps", "1", "--batch-scans", batch, "--data"])
            .arg(&data)
            .args(["--config", cfg.to_str().unwrap(), "--out"])
            .arg(dir.join(run))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let pid = child.id();
        let mut status = 0;
        // SAFETY: rusage is a plain struct we own; wait4 fills it for the child we started.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        let r = unsafe { libc::wait4(pid as libc::pid_t, &mut status, 0, &mut ru) };
        assert_eq!(r, pid as libc::pid_t);
        let mut out = String::new();
        use std::io::Read;
        child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
        child.stderr.take().unwrap().read_to_string(&mut out).unwrap();
        assert!(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "{out}");
        (ru.ru_maxrss as f64 / 1024.0, out)
    };
    let (one, _) = peak("1", "one");
    let (many, out) = peak("24", "many");
    assert!(out.contains("1 steps of 24 scan(s)"), "{out}");
    eprintln!("peak RSS: {one:.0} MiB with 1 scan per step, {many:.0} MiB with 24");
    // Each sample of this dataset is a few MB: 24 held at once would add about 75 MB.
    assert!(many < one * 1.2 + 15.0, "peak RSS {many:.0} MiB with 24 scans per step against {one:.0} MiB with 1");
}

#[test]
fn a_second_run_in_a_folder_in_use_is_refused_and_a_stale_lock_is_taken_over() {
    let dir = temp_dir("lock");
    let cfg = config(&dir, &[]);
    let run = dir.join("run");
    // The first run writes no checkpoint before it is killed, so the folder can be trained in again.
    let long = dir.join("long");
    std::fs::create_dir_all(&long).unwrap();
    let long_cfg = config(&long, &[("run.checkpoint_every", "100000")]);
    let mut first = panoster()
        .args(["train", "--threads", "1", "--quiet", "--steps", "100000", "--data"])
        .arg(dataset())
        .args(["--config", long_cfg.to_str().unwrap(), "--out"])
        .arg(&run)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let lock = run.join("run.lock");
    let t0 = Instant::now();
    while !lock.exists() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the first run never took the lock");
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "1"]);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains(&run.display().to_string()) && t.contains("in use by another run"), "{t}");
    assert!(t.contains(&format!("pid {}", first.id())), "{t}");
    // SIGKILL: the lock stays behind, naming a process that is gone.
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(lock.exists());
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "2"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("taking over the stale lock") && t.contains(&format!("pid {}", first.id())), "{t}");
    assert!(!lock.exists(), "released at the end of the run");
    // --resume takes and releases it too.
    let o = train(&["--resume", "--out", run.to_str().unwrap(), "--steps", "3"]);
    assert!(o.status.success() && text(&o).contains("resuming from"), "{}", text(&o));
    assert!(!lock.exists());
}

#[test]
fn threads_far_above_the_cores_are_refused_by_every_subcommand() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let too_many = (4 * cores + 1).to_string();
    let dir = temp_dir("threads");
    let d = dir.to_str().unwrap();
    let runs: [&[&str]; 5] = [
        &["train", "--dry-run"],
        &["infer", "--checkpoint", d, "--data", d, "--out", d],
        &["eval", "--dataset", d, "--predictions", d],
        &["synth", "--out", d],
        &["bench", "train-memory-tiny"],
    ];
    for args in runs {
        let o = panoster().args(args).args(["--threads", &too_many]).output().unwrap();
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {t}");
        assert!(t.contains(&format!("--threads {too_many}")) && t.contains("at most"), "{args:?}: {t}");
    }
    let o = panoster().args(["train", "--dry-run", "--threads", &(cores + 1).to_string()]).output().unwrap();
    let t = text(&o);
    assert!(o.status.success() && t.contains("warning: --threads"), "{t}");
}

#[test]
fn inference_prints_progress_lines_when_stdout_is_not_a_terminal() {
    let dir = temp_dir("infer-progress");
    let cfg = config(&dir, &[]);
    let run = dir.join("run");
    let o = train(&["--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--steps", "1"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = panoster()
        .args(["infer", "--threads", "1", "--split", "valid", "--checkpoint"])
        .arg(run.join("last.safetensors"))
        .arg("--data")
        .arg(dataset())
        .arg("--out")
        .arg(dir.join("pred"))
        .output()
        .unwrap();
    let t = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", text(&o));
    assert!(t.contains("infer: 1/2 scans") && t.contains("infer: 2/2 scans, "), "{t}");
    assert!(t.contains("scans/s, ETA"), "{t}");
}

//! `panoster train --batch-scans`: a run of two-scan steps logs every step with both scans' points and
//! resumes bit for bit; a build without the `mpi` feature refuses to run as one of several MPI ranks.

mod common;

use common::*;

fn points(run: &std::path::Path) -> Vec<usize> {
    train::metrics::read_log(&run.join("metrics.jsonl"))
        .unwrap()
        .into_iter()
        .filter_map(|r| match r {
            train::metrics::Record::Train(t) => Some(t.points),
            _ => None,
        })
        .collect()
}

#[test]
fn two_scan_steps_run_and_resume_bit_for_bit() {
    let dir = temp_dir("batches");
    let cfg = config(&dir, &[]);
    let cfg = cfg.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let o = train(&["--config", cfg, "--out", a.to_str().unwrap(), "--steps", "4", "--batch-scans", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("4 steps of 2 scan(s)"), "{}", text(&o));
    let o = train(&["--config", cfg, "--out", b.to_str().unwrap(), "--steps", "2", "--batch-scans", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    // The batch is part of the run: a resume may not change it.
    let o = train(&["--resume", "--out", b.to_str().unwrap(), "--steps", "4", "--batch-scans", "3"]);
    assert!(!o.status.success() && text(&o).contains("batch_scans = 2"), "{}", text(&o));
    let o = train(&["--resume", "--out", b.to_str().unwrap(), "--steps", "4"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(train_losses(&a), train_losses(&b));
    let (ca, cb) = (
        train::checkpoint::load(&a.join("last.safetensors")).unwrap(),
        train::checkpoint::load(&b.join("last.safetensors")).unwrap(),
    );
    assert_eq!(ca.tensors, cb.tensors);
    // Each step's points are two scans' worth: more than any one-scan step of the same run's first scan.
    let one = dir.join("one");
    let o = train(&["--config", cfg, "--out", one.to_str().unwrap(), "--steps", "1"]);
    assert!(o.status.success(), "{}", text(&o));
    let (two, single) = (points(&a), points(&one));
    assert_eq!(two.len(), 4);
    assert!(two[0] > single[0], "step 1 of two scans has {} points, of one scan {}", two[0], single[0]);
}

#[cfg(not(feature = "mpi"))]
#[test]
fn without_mpi_a_run_under_mpirun_is_refused() {
    let dir = temp_dir("nompi");
    let out = dir.join("run");
    let o = panoster()
        .args(["train", "--dry-run", "--out", out.to_str().unwrap()])
        .env("OMPI_COMM_WORLD_SIZE", "2")
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).contains("built without MPI"), "{}", text(&o));
    let o = panoster().args(["train", "--dry-run", "--mpi"]).output().unwrap();
    assert!(!o.status.success() && text(&o).contains("--features mpi"), "{}", text(&o));
}

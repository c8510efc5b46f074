//! `panoster bench` entries of the `eval` crate: throughput of the official panoptic scorer on a
//! validation-split-sized set of label files, reading only vs reading and scoring.
//!
//! The set is written to a temporary folder first: `PANOSTER_BENCH_EVAL_SCANS` scans (default 4,071,
//! the size of SemanticKITTI's sequence 08) of about 110k points, gt and prediction, so about 1 MB per
//! scan. The gt is the labels of scans of the built-in simulator (beam by beam, as KITTI's files); the
//! prediction gets every kind of mistake the metric cares about (split, merged, missed and mis-classed
//! objects, stuff confusions, scattered wrong points) so that the scorer sees realistic segment counts.

use crate::error::{BenchError, Result};
use crate::harness::{time_it, Ctx, Entry, Measurement, Run, Timing};
use eval::panoptic::{evaluate_pairs, PanopticEval, ScanPair, DEFAULT_MIN_POINTS};
use kitti::{read_labels, TempDir, TRAIN_TO_RAW};
use rayon::prelude::*;
use serde_json::json;
use sim::SplitMix64;
use std::collections::BTreeMap;
use std::path::Path;

/// This crate's entries.
pub(crate) fn entries() -> Vec<Entry> {
    vec![Entry { name: "eval_scoring", group: "eval", run: Run::Measure(bench_scoring) }]
}

fn label(raw: u16, inst: u16) -> u32 {
    ((inst as u32) << 16) | raw as u32
}

/// Distinct scenes simulated for the ground truth; scan k of the set takes scene k mod this (the scorer's
/// work depends on the segments of a scan, not on whether another scan has the same).
const SCENES: u64 = 8;

/// The ground truth of the set: the labels of `SCENES` simulated scans, beam by beam as in KITTI's files.
fn simulated_labels() -> Vec<Vec<u32>> {
    (0..SCENES).into_par_iter().map(|s| sim::simulate_scan(1000 + s, &Default::default()).1).collect()
}

/// A prediction of `gt` with every kind of mistake the metric cares about, drawn from `seed`: objects
/// split in two, merged with the previous one, given another thing class or missed (predicted as road),
/// stuff runs confused with another stuff class, and wrong points in short bursts (1-4 points, about
/// 2.5 % of the points).
fn predicted_with_mistakes(gt: &[u32], seed: u64) -> Vec<u32> {
    let mut rng = SplitMix64::new(seed);
    let train_raw = |l: u32| TRAIN_TO_RAW[kitti::raw_to_train((l & 0xFFFF) as u16).unwrap_or(0) as usize];
    // Each object's predicted labels (first half, second half of its points), in order of appearance.
    let mut objects: BTreeMap<u32, (u32, u32)> = BTreeMap::new();
    let (mut next_id, mut previous) = (1u16, None);
    for &l in gt.iter().filter(|&&l| l >> 16 != 0) {
        if objects.contains_key(&l) {
            continue;
        }
        let right = label(train_raw(l), next_id);
        let fate = match (rng.below(20), previous) {
            (0 | 1, _) => (right, label(train_raw(l), next_id + 1)),
            (2, Some(p)) => (p, p),
            (3, _) => {
                let other = label(rng.pick(&[18u16, 20, 30, 31, 10]), next_id);
                (other, other)
            }
            (4, _) => (label(40, 0), label(40, 0)),
            _ => (right, right),
        };
        next_id += 2;
        previous = Some(fate.0);
        objects.insert(l, fate);
    }
    let mut seen: BTreeMap<u32, usize> = BTreeMap::new();
    let counts = gt.iter().fold(BTreeMap::<u32, usize>::new(), |mut m, &l| {
        *m.entry(l).or_default() += 1;
        m
    });
    let mut pred = Vec::with_capacity(gt.len());
    // (gt label, predicted raw id) of the current run of one stuff label.
    let mut stuff_run = (u32::MAX, 0u16);
    for &l in gt {
        let p = match objects.get(&l) {
            Some(&(a, b)) => {
                let k = seen.entry(l).or_default();
                *k += 1;
                if *k * 2 <= counts[&l] {
                    a
                } else {
                    b
                }
            }
            None => {
                // A run of one stuff label is predicted alike: usually right, sometimes another class.
                if l != stuff_run.0 {
                    let confused = rng.below(10) == 0;
                    stuff_run = (l, if confused { rng.pick(&[40u16, 48, 44, 72, 70, 50]) } else { train_raw(l) });
                }
                label(stuff_run.1, 0)
            }
        };
        pred.push(p);
    }
    let mut a = rng.below(100) as usize;
    while a < pred.len() {
        let wrong = label(TRAIN_TO_RAW[1 + rng.below(19) as usize], 0);
        let end = (a + 1 + rng.below(4) as usize).min(pred.len());
        pred[a..end].fill(wrong);
        a = end + rng.below(200) as usize;
    }
    pred
}

/// Fractions of consecutive points whose gt label changes, and whose (gt, pred) pair changes: the
/// scorer's work grows with the second.
fn run_fractions(gt: &[u32], pred: &[u32]) -> (f64, f64) {
    let n = gt.len().saturating_sub(1).max(1) as f64;
    let g = gt.windows(2).filter(|w| w[0] != w[1]).count() as f64;
    let p = (1..gt.len()).filter(|&i| gt[i] != gt[i - 1] || pred[i] != pred[i - 1]).count() as f64;
    (g / n, p / n)
}

fn bytes_of(labels: &[u32]) -> Vec<u8> {
    labels.iter().flat_map(|l| l.to_le_bytes()).collect()
}

/// Writes `n` scans (simulated gt and predictions with mistakes, sequence 08) under `root`; plain writes,
/// no fsync.
fn write_set(root: &Path, n: usize) -> Result<Vec<ScanPair>> {
    let scenes = simulated_labels();
    let seq = root.join("sequences").join("08");
    let (gt_dir, pred_dir) = (seq.join("labels"), seq.join("predictions"));
    for d in [&gt_dir, &pred_dir] {
        std::fs::create_dir_all(d).map_err(|e| BenchError::io(d, "cannot create", e))?;
    }
    (0..n)
        .into_par_iter()
        .map(|k| {
            let gt = &scenes[k % scenes.len()];
            let pred = predicted_with_mistakes(gt, k as u64);
            let pair = ScanPair {
                gt: gt_dir.join(format!("{k:06}.label")),
                pred: pred_dir.join(format!("{k:06}.label")),
                velodyne: seq.join("velodyne").join(format!("{k:06}.bin")),
            };
            std::fs::write(&pair.gt, bytes_of(gt)).map_err(|e| BenchError::io(&pair.gt, "cannot write", e))?;
            std::fs::write(&pair.pred, bytes_of(&pred)).map_err(|e| BenchError::io(&pair.pred, "cannot write", e))?;
            Ok(pair)
        })
        .collect()
}

/// Reads both label files of every pair in parallel, exactly as the scorer does, without scoring.
fn read_all(pairs: &[ScanPair]) -> Result<usize> {
    pairs
        .par_iter()
        .map(|p| {
            let g = read_labels(&p.gt, None)?;
            let q = read_labels(&p.pred, None)?;
            Ok(std::hint::black_box(g.len() + q.len()))
        })
        .try_reduce(|| 0, |a, b| Ok(a + b))
}

/// CPU time of the whole process so far (all threads, user and kernel), nanoseconds, from Linux's
/// per-thread `schedstat`; `None` where that is not available. On a shared machine the CPU time of a
/// run is a steadier cost figure than its wall time.
fn process_cpu_ns() -> Option<u64> {
    let mut total = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

/// Times one run of `f` (wall, via `time_it`) and its CPU time.
fn timed<R>(once: &Ctx, f: impl FnMut() -> R) -> (Timing, Option<f64>) {
    let c0 = process_cpu_ns();
    let t = time_it(once, f);
    let cpu = match (c0, process_cpu_ns()) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a) as f64 * 1e-9),
        _ => None,
    };
    (t, cpu)
}

fn median_f(mut v: Vec<Option<f64>>) -> Option<f64> {
    if v.iter().any(|x| x.is_none()) {
        return None;
    }
    v.sort_by(|a, b| a.unwrap_or(0.0).total_cmp(&b.unwrap_or(0.0)));
    v[v.len() / 2]
}

/// The median time (and largest peak memory) of single-run timings.
fn median(mut runs: Vec<Timing>) -> Timing {
    runs.sort_by(|a, b| a.median_s.total_cmp(&b.median_s));
    Timing {
        median_s: runs[runs.len() / 2].median_s,
        peak_extra_bytes: runs.iter().map(|t| t.peak_extra_bytes).max().unwrap_or(0),
    }
}

fn bench_scoring(ctx: &Ctx) -> Result<Vec<Measurement>> {
    let n: usize = match std::env::var("PANOSTER_BENCH_EVAL_SCANS") {
        Ok(v) => v.parse().map_err(|_| BenchError::Usage(format!("PANOSTER_BENCH_EVAL_SCANS={v}: not a number")))?,
        Err(_) => 4071,
    };
    if n == 0 {
        return Err(BenchError::Usage("PANOSTER_BENCH_EVAL_SCANS must be at least 1".into()));
    }
    let dir = TempDir::new("bench-eval")?;
    let t = std::time::Instant::now();
    let pairs = write_set(&dir, n)?;
    let gen_s = t.elapsed().as_secs_f64();
    let points: usize = read_all(&pairs[..1])? / 2;
    let (gt_runs, pair_runs) = run_fractions(&read_labels(&pairs[0].gt, None)?, &read_labels(&pairs[0].pred, None)?);
    let total_mb =
        pairs.iter().map(|p| std::fs::metadata(&p.gt).map(|m| 2 * m.len()).unwrap_or(0)).sum::<u64>() as f64 / 1e6;
    let base = json!({"scans": n, "points_first_scan": points, "files_mb": total_mb.round(),
                      "generated_in_s": (gen_s * 10.0).round() / 10.0,
                      "gt_label_changes": (gt_runs * 1e4).round() / 1e4,
                      "pair_label_changes": (pair_runs * 1e4).round() / 1e4});
    let with = |extra: serde_json::Value| {
        let mut v = base.clone();
        if let (Some(m), Some(e)) = (v.as_object_mut(), extra.as_object()) {
            m.extend(e.clone());
        }
        v
    };

    // Scoring alone, from memory, on a subset that fits comfortably in RAM.
    let m = n.min(256);
    let in_memory: Vec<(Vec<u32>, Vec<u32>)> = pairs[..m]
        .par_iter()
        .map(|p| Ok((read_labels(&p.gt, None)?, read_labels(&p.pred, None)?)))
        .collect::<Result<_, kitti::FileError>>()?;
    let score_in_memory = || -> Result<usize> {
        let per_scan: Vec<PanopticEval> = in_memory
            .par_iter()
            .map(|(g, p)| {
                let mut e = PanopticEval::new(DEFAULT_MIN_POINTS);
                e.add_scan(g, p).map(|_| e)
            })
            .collect::<Result<_, eval::EvalError>>()?;
        Ok(per_scan.len())
    };
    // The three measurements alternate, one run each per round, so that a change in the machine's load
    // (it is shared) or the kernel writing the fresh files back to disk hits them alike.
    for _ in 0..ctx.warmup {
        read_all(&pairs)?;
        evaluate_pairs(&pairs, DEFAULT_MIN_POINTS, &|| {})?;
        score_in_memory()?;
    }
    let once = Ctx { repeat: 1, warmup: 0, threads: ctx.threads, data: None };
    let (mut tr, mut tb, mut ts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut cr, mut cb, mut cs) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..ctx.repeat.max(1) {
        let mut err = None;
        let (t, c) = timed(&once, || read_all(&pairs).map_err(|e| err = Some(e)).ok());
        tr.push(t);
        cr.push(c);
        let (t, c) =
            timed(&once, || evaluate_pairs(&pairs, DEFAULT_MIN_POINTS, &|| {}).map_err(|e| err = Some(e.into())).ok());
        tb.push(t);
        cb.push(c);
        let (t, c) = timed(&once, || score_in_memory().map_err(|e| err = Some(e)).ok());
        ts.push(t);
        cs.push(c);
        if let Some(e) = err {
            return Err(e);
        }
    }
    let (t_read, t_both, t_score) = (median(tr), median(tb), median(ts));
    let (c_read, c_both, c_score) = (median_f(cr), median_f(cb), median_f(cs));
    let round3 = |x: f64| (x * 1000.0).round() / 1000.0;
    // CPU-time ratios (per scan): scoring alone over reading alone, and the extra of read+score.
    let cpu_ratio = match (c_read, c_score) {
        (Some(r), Some(s)) => json!(round3((s / m as f64) / (r / n as f64))),
        _ => json!(null),
    };
    let cpu_extra = match (c_read, c_both) {
        (Some(r), Some(b)) => json!(round3(b / r - 1.0)),
        _ => json!(null),
    };
    let cpu_ms = |c: Option<f64>, k: usize| c.map(|c| round3(c * 1e3 / k as f64));
    let read_per_scan = t_read.median_s / n as f64;
    let score_per_scan = t_score.median_s / m as f64;
    let both_per_scan = t_both.median_s / n as f64;
    let th = ctx.threads;
    Ok(vec![
        Measurement::new(
            "eval_read",
            with(json!({"what": "read gt + pred labels", "cpu_ms_per_scan": cpu_ms(c_read, n)})),
            th,
            t_read,
        )
        .items(n as f64, "scans"),
        Measurement::new(
            "eval_read_score",
            with(json!({"what": "read + score (panoster eval)", "cpu_ms_per_scan": cpu_ms(c_both, n),
                        "extra_wall_over_read": round3(both_per_scan / read_per_scan - 1.0),
                        "extra_cpu_over_read": cpu_extra})),
            th,
            t_both,
        )
        .items(n as f64, "scans"),
        Measurement::new(
            "eval_score_only",
            with(json!({"what": "score labels in memory", "scans_scored": m, "cpu_ms_per_scan": cpu_ms(c_score, m),
                        "score_wall_over_read_wall": round3(score_per_scan / read_per_scan),
                        "score_cpu_over_read_cpu": cpu_ratio})),
            th,
            t_score,
        )
        .items(m as f64, "scans"),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn predictions_have_mistakes_and_are_deterministic() {
        let gt = sim::simulate_scan(1000, &Default::default()).1;
        let pred = predicted_with_mistakes(&gt, 3);
        assert_eq!(gt.len(), pred.len());
        assert_eq!(predicted_with_mistakes(&gt, 3), pred);
        assert_ne!(predicted_with_mistakes(&gt, 4), pred);
        let (gt_runs, pair_runs) = run_fractions(&gt, &pred);
        assert!(gt_runs > 0.005, "gt run fraction {gt_runs}");
        assert!(pair_runs > gt_runs && pair_runs < 0.15, "pair run fraction {pair_runs} (gt {gt_runs})");
        let mut e = PanopticEval::new(DEFAULT_MIN_POINTS);
        e.add_scan(&gt, &pred).unwrap();
        let s = e.summary();
        // Imperfect but far from random; several things matched, some missed.
        assert!(s.pq > 0.05 && s.pq < 0.9, "pq {}", s.pq);
        let car = s.class(1).unwrap();
        assert!(car.tp >= 1 && car.fp + car.fn_ >= 1, "{car:?}");
    }
}

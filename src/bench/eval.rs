//! `panoster bench` entries of the `eval` crate: throughput of the official panoptic scorer on a
//! validation-split-sized set of synthetic label files, reading only vs reading and scoring.
//!
//! The set is written to a temporary folder first: `PANOSTER_BENCH_EVAL_SCANS` scans (default 4,071,
//! the size of SemanticKITTI's sequence 08) of about 124k points, gt and prediction, so about 1 MB per
//! scan. The gt imitates a ring-ordered 64-beam scan (stuff in azimuth sectors and beam bands, 10-30
//! things painted over them, lane markings, moving cars, unlabeled points); the prediction gets every
//! kind of mistake the metric cares about (split, merged, missed and mis-classed objects, stuff
//! confusions, dilated borders, scattered wrong points) so that the scorer sees realistic segment counts.

use super::{time_it, Ctx, Entry, Measurement, Run, Timing};
use crate::error::{CliError, Result};
use eval::panoptic::{evaluate_pairs, PanopticEval, ScanPair, DEFAULT_MIN_POINTS};
use kitti::{read_labels, TRAIN_TO_RAW};
use rayon::prelude::*;
use serde_json::json;
use std::path::{Path, PathBuf};

/// This crate's entries.
pub fn entries() -> Vec<Entry> {
    vec![Entry { name: "eval_scoring", group: "eval", run: Run::Measure(bench_scoring) }]
}

/// SplitMix64: a tiny deterministic generator for the synthetic labels.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: u64) -> u64 {
        ((self.next() >> 32) * n) >> 32
    }

    fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len() as u64) as usize]
    }
}

fn label(raw: u16, inst: u16) -> u32 {
    ((inst as u32) << 16) | raw as u32
}

const RINGS: usize = 64;

/// One synthetic scan, ring-major like a KITTI `.bin`: (gt labels, predicted labels).
fn synth_scan(seed: u64) -> (Vec<u32>, Vec<u32>) {
    let mut rng = Rng(seed.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ 0x5EED);
    let width = 1900 + rng.below(80) as usize; // azimuth steps per ring: ~124k points in all
                                               // Stuff: azimuth sectors, each with a ground, a side and a high class (raw ids).
    let mut sector_of = vec![0usize; width];
    let mut sectors: Vec<[u16; 3]> = Vec::new();
    let mut a = 0;
    while a < width {
        let w = 60 + rng.below(300) as usize;
        let ground = rng.pick(&[40, 40, 40, 48, 48, 44, 72, 49]);
        let side = rng.pick(&[50, 50, 70, 70, 51, 72, 48]);
        let high = rng.pick(&[50, 70, 70, 71, 80, 81, 0, 52]);
        for s in sector_of.iter_mut().skip(a).take(w) {
            *s = sectors.len();
        }
        sectors.push([ground, side, high]);
        a += w;
    }
    // Predicted stuff per sector: usually right (one raw id per class), sometimes confused.
    let stuff_pred = |raw: u16, rng: &mut Rng| -> u16 {
        let train = kitti::raw_to_train(raw).unwrap_or(0);
        if rng.below(10) == 0 {
            rng.pick(&[40, 48, 44, 72, 70, 50])
        } else {
            TRAIN_TO_RAW[train as usize]
        }
    };
    let sector_pred: Vec<[u16; 3]> = sectors
        .iter()
        .map(|s| [stuff_pred(s[0], &mut rng), stuff_pred(s[1], &mut rng), stuff_pred(s[2], &mut rng)])
        .collect();
    let band = |r: usize| {
        if r >= 40 {
            0
        } else if r >= 16 {
            1
        } else {
            2
        }
    };
    // Things: boxes in (ring, azimuth), with a fate for the prediction.
    struct Obj {
        r0: usize,
        r1: usize,
        a0: usize,
        a1: usize,
        gt: u32,
        pred_a: u32,
        pred_b: u32,
    }
    let n_obj = 10 + rng.below(21) as usize;
    let mut objs: Vec<Obj> = Vec::with_capacity(n_obj);
    let mut pred_id = 1u16;
    for k in 0..n_obj {
        let raw = rng.pick(&[10, 10, 10, 10, 10, 252, 252, 18, 20, 13, 30, 30, 254, 31, 11, 15, 32]);
        let (h, w) = match raw {
            10 | 252 | 18 | 20 | 13 => (6 + rng.below(18) as usize, 25 + rng.below(220) as usize),
            _ => (4 + rng.below(10) as usize, 6 + rng.below(30) as usize),
        };
        let r0 = 16 + rng.below((RINGS - 16 - h) as u64) as usize;
        let a0 = rng.below((width - w) as u64) as usize;
        let gt = label(raw, k as u16 + 1);
        let right = label(kitti::TRAIN_TO_RAW[kitti::raw_to_train(raw).unwrap_or(0) as usize], pred_id);
        let fate = rng.below(20);
        let (pred_a, pred_b) = match fate {
            0 | 1 => (right, label(right as u16, pred_id + 1)), // split in two
            2 if k > 0 => (objs[k - 1].pred_a, objs[k - 1].pred_a), // merged with the previous one
            3 => {
                let other = rng.pick(&[18u16, 20, 30, 31, 10]);
                (label(other, pred_id), label(other, pred_id))
            }
            4 => (0, 0), // missed: the stuff prediction below shows through
            _ => (right, right),
        };
        pred_id += 2;
        objs.push(Obj { r0, r1: r0 + h, a0, a1: a0 + w, gt, pred_a, pred_b });
    }
    let mut gt = Vec::with_capacity(RINGS * width);
    let mut pred = Vec::with_capacity(RINGS * width);
    let mut ring_gt = vec![0u32; width];
    let mut ring_pred = vec![0u32; width];
    for r in 0..RINGS {
        let b = band(r);
        for a in 0..width {
            let raw = sectors[sector_of[a]][b];
            // Lane markings: short stripes of raw 60 on road, predicted as road.
            let lane = raw == 40 && r >= 48 && (a / 7) % 23 == 0;
            ring_gt[a] = label(if lane { 60 } else { raw }, 0);
            ring_pred[a] = label(sector_pred[sector_of[a]][b], 0);
        }
        for o in objs.iter().filter(|o| r >= o.r0 && r < o.r1) {
            let mid = (o.a0 + o.a1) / 2;
            ring_gt[o.a0..o.a1].fill(o.gt);
            if o.pred_a != 0 {
                // Borders dilated by up to 2 steps on each side.
                let (lo, hi) = (o.a0.saturating_sub(2), (o.a1 + 2).min(width));
                ring_pred[lo..mid].fill(o.pred_a);
                ring_pred[mid..hi].fill(o.pred_b);
            }
        }
        // Wrong predictions in short bursts (1-4 points, about 2.5 % of the points) and unlabeled gt
        // in bursts of 1-6 (about 3 %): with the borders above, the gt changes label about every 38
        // points, as in the real sample scans (2.6 % of consecutive gt labels differ).
        let mut a = rng.below(100) as usize;
        while a < width {
            let wrong = label(TRAIN_TO_RAW[1 + rng.below(19) as usize], 0);
            let end = (a + 1 + rng.below(4) as usize).min(width);
            ring_pred[a..end].fill(wrong);
            a = end + rng.below(200) as usize;
        }
        let mut a = rng.below(100) as usize;
        while a < width {
            let end = (a + 1 + rng.below(6) as usize).min(width);
            ring_gt[a..end].fill(label(rng.pick(&[0, 0, 1]), 0));
            a = end + rng.below(230) as usize;
        }
        gt.extend_from_slice(&ring_gt);
        pred.extend_from_slice(&ring_pred);
    }
    (gt, pred)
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

/// Writes `n` synthetic scans (gt and predictions, sequence 08) under `root`; plain writes, no fsync.
fn write_set(root: &Path, n: usize) -> Result<Vec<ScanPair>> {
    let seq = root.join("sequences").join("08");
    let (gt_dir, pred_dir) = (seq.join("labels"), seq.join("predictions"));
    for d in [&gt_dir, &pred_dir] {
        std::fs::create_dir_all(d).map_err(|e| CliError::io(d, "cannot create", e))?;
    }
    (0..n)
        .into_par_iter()
        .map(|k| {
            let (gt, pred) = synth_scan(k as u64);
            let pair = ScanPair {
                gt: gt_dir.join(format!("{k:06}.label")),
                pred: pred_dir.join(format!("{k:06}.label")),
                velodyne: seq.join("velodyne").join(format!("{k:06}.bin")),
            };
            std::fs::write(&pair.gt, bytes_of(&gt)).map_err(|e| CliError::io(&pair.gt, "cannot write", e))?;
            std::fs::write(&pair.pred, bytes_of(&pred)).map_err(|e| CliError::io(&pair.pred, "cannot write", e))?;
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

/// Removes the temporary folder when dropped (also on errors).
struct TempSet(PathBuf);

impl Drop for TempSet {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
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
        Ok(v) => v.parse().map_err(|_| CliError::Usage(format!("PANOSTER_BENCH_EVAL_SCANS={v}: not a number")))?,
        Err(_) => 4071,
    };
    if n == 0 {
        return Err(CliError::Usage("PANOSTER_BENCH_EVAL_SCANS must be at least 1".into()));
    }
    let dir = TempSet(std::env::temp_dir().join(format!("panoster-bench-eval-{}", std::process::id())));
    let _ = std::fs::remove_dir_all(&dir.0);
    let t = std::time::Instant::now();
    let pairs = write_set(&dir.0, n)?;
    let gen_s = t.elapsed().as_secs_f64();
    let points: usize = read_all(&pairs[..1])? / 2;
    let (gt_runs, pair_runs) = {
        let (g, p) = synth_scan(0);
        run_fractions(&g, &p)
    };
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
    fn synthetic_scans_are_realistic_and_deterministic() {
        let (gt, pred) = synth_scan(3);
        assert_eq!(gt.len(), pred.len());
        assert!((120_000..=128_000).contains(&gt.len()), "{}", gt.len());
        assert_eq!(synth_scan(3), (gt.clone(), pred.clone()));
        let (gt_runs, pair_runs) = run_fractions(&gt, &pred);
        // The real sample scans: 2.6 % of consecutive gt labels differ.
        assert!((0.015..0.04).contains(&gt_runs), "gt run fraction {gt_runs}");
        assert!(pair_runs > gt_runs && pair_runs < 0.1, "pair run fraction {pair_runs}");
        let mut e = PanopticEval::new(DEFAULT_MIN_POINTS);
        e.add_scan(&gt, &pred).unwrap();
        let s = e.summary();
        // Imperfect but far from random; several things matched, some missed.
        assert!(s.pq > 0.05 && s.pq < 0.9, "pq {}", s.pq);
        let car = s.class(1).unwrap();
        assert!(car.tp >= 1 && car.fp + car.fn_ >= 1, "{car:?}");
    }
}

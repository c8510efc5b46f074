//! `panoster bench` entries `train-memory-<preset>` (group `memory`): the peak resident set and the peak
//! heap (the counting allocator) of training steps of each preset, beside the estimate `panoster train`
//! checks against the machine's memory (`train::memory`). Each runs two steps as the training loop does (the scans of a batch
//! one after another, each dropped once added; `data.prefetch` more samples alive, as the loader holds
//! them) on samples of the bench scan, from before the state is allocated to the end of the second step
//! (the first makes the optimiser's state). It reports both peaks, the estimate and its heap part, and
//! their ratios. Run one entry per process: the buffer pool of an earlier entry would lower the next one's
//! resident-set figure.
//!
//! The scan: the first real sample scan (`--data`, default `../shared/data/semantickitti-sample`) or a
//! synthetic one, prepared at the preset's own settings (PanosterK: its subsampling cell and point cap).

use crate::alloc_stats;
use crate::error::Result;
use crate::harness::{Ctx, Entry, Measurement, Run, Timing};
use crate::rss::{peak_rss, reset_peak_rss};
use crate::scan::bench_scan;
use model::{PanosterK, PanosterS};
use rand::SeedableRng;
use serde_json::json;
use std::time::Instant;
use train::batch::{apply_update, exchange, scan_gradient, LocalSum};
use train::config::TrainConfig;
use train::data::DatasetStats;
use train::distributed::SingleProcess;
use train::memory::{estimate, MemoryEstimate};
use train::network::TrainNetwork;
use train::state::TrainState;

/// This file's entries.
pub(crate) fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "train-memory-tiny", group: "memory", run: Run::Measure(|c| kpconv(c, "tiny")) },
        Entry { name: "train-memory-paper", group: "memory", run: Run::Measure(|c| kpconv(c, "paper")) },
        Entry { name: "train-memory-tiny-s", group: "memory", run: Run::Measure(|c| salsanext(c, "tiny-s")) },
        Entry { name: "train-memory-paper-s", group: "memory", run: Run::Measure(|c| salsanext(c, "paper-s")) },
    ]
}

const MIB: f64 = (1u64 << 20) as f64;

/// PanosterK samples of the bench scan at the preset's own cell and cap, one per slot.
fn kpconv(ctx: &Ctx, preset: &str) -> Result<Vec<Measurement>> {
    let cfg = TrainConfig::preset(preset)?;
    let (raw, source) = bench_scan(ctx.data.as_deref())?;
    let m = cfg.kpconv()?;
    let limits = ops::pyramid::DEFAULT_LIMITS[..m.layers()].to_vec();
    let pyramid = m.pyramid_config(limits.clone());
    let make = |seed: u64| -> Result<train::kpconv::Sample> {
        use train::kpconv::{build_sample, prepare};
        let mut p = prepare::subsample_scan(&raw, cfg.data.crop_radius, m.first_dl, &source)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        prepare::cap_points(&mut p, cfg.data.max_points, &mut rng);
        Ok(build_sample(p, (0, 0), cfg.data.features, Some((&cfg.augment, &mut rng)), &pyramid)?)
    };
    let first = make(0)?;
    let sizes = first.geometry.sizes();
    let stats = DatasetStats {
        layer_shares: sizes.iter().map(|&n| n as f64 / sizes[0] as f64).collect(),
        ..DatasetStats::uniform(limits, first.len() as f64)
    };
    measure::<PanosterK<f32>>(ctx, &cfg, &stats, make, &source)
}

/// PanosterS samples of the bench scan at the preset's image size, one per slot.
fn salsanext(ctx: &Ctx, preset: &str) -> Result<Vec<Measurement>> {
    let cfg = TrainConfig::preset(preset)?;
    let (raw, source) = bench_scan(ctx.data.as_deref())?;
    let make = |seed: u64| -> Result<train::range::sample::RangeSample> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut s = train::range::sample::range_sample(&raw, &cfg, Some(&mut rng), (0, 0))?;
        s.dropout_seed = seed;
        Ok(s)
    };
    let valid = make(0)?.valid.len() as f64;
    let stats = DatasetStats::uniform(Vec::new(), valid);
    measure::<PanosterS<f32>>(ctx, &cfg, &stats, make, &source)
}

/// Two steps of `M` from an empty state, samples made by `make(seed)`: the peak heap over them against
/// the estimate at the dataset statistics `stats`.
fn measure<M: TrainNetwork>(
    ctx: &Ctx,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    make: impl Fn(u64) -> Result<M::Sample>,
    source: &str,
) -> Result<Vec<Measurement>> {
    let est: MemoryEstimate = estimate::<M>(cfg, Some(stats))?;
    let rss_ok = reset_peak_rss();
    let rss_before = peak_rss().unwrap_or(0);
    let base = alloc_stats::reset_peak();
    let started = Instant::now();
    let one_sample = {
        let before = alloc_stats::live_bytes();
        let s = make(u64::MAX)?;
        let b = alloc_stats::live_bytes() - before;
        drop(s);
        b
    };
    let mut state = TrainState::<M>::new(cfg)?;
    let state_bytes = alloc_stats::live_bytes() - base;
    // The samples alive at once in the loop: the one trained on and `prefetch` ahead.
    let mut ahead: std::collections::VecDeque<M::Sample> =
        (0..cfg.data.prefetch as u64).map(&make).collect::<Result<_>>()?;
    let mut next_seed = cfg.data.prefetch as u64;
    let mut tape_peak = 0usize;
    for _ in 0..2 {
        let step = state.step + 1;
        let start = Instant::now();
        let mut sum = LocalSum::default();
        for _ in 0..cfg.optim.batch_scans {
            ahead.push_back(make(next_seed)?);
            next_seed += 1;
            let sample = ahead.pop_front().ok_or_else(|| train::TrainError::invalid("bench", "no sample"))?;
            let before = alloc_stats::live_bytes();
            let outer = alloc_stats::peak_bytes();
            alloc_stats::reset_peak();
            let g = scan_gradient(&state, &sample, cfg, stats, step)?;
            tape_peak = tape_peak.max(alloc_stats::peak_bytes() - before);
            // Keep the span's peak: the per-scan reset above lowered it.
            alloc_stats::raise_peak(outer);
            drop(sample);
            sum.add(g, step)?;
        }
        let summed = exchange(sum.finish(step), &SingleProcess, step)?;
        apply_update(&mut state, summed, cfg, start)?;
    }
    let seconds = started.elapsed().as_secs_f64();
    let measured = alloc_stats::peak_bytes() - base;
    let rss = rss_ok.then(|| peak_rss().unwrap_or(0).saturating_sub(rss_before) as f64 / MIB);
    let ratio = est.heap() / measured as f64;
    let rss_ratio = rss.map(|r| est.total() / MIB / r);
    let name = format!("train-memory-{}", cfg.preset);
    println!(
        "{name}: estimate {:.0} MiB, peak RSS above the start {} (estimate/measured {}); heap estimate {:.0} MiB, \
         measured peak heap {:.0} MiB ({ratio:.3}); state {:.0} MiB (estimated {:.0}), one scan's tape {:.0} MiB \
         (estimated {:.0})",
        est.total() / MIB,
        rss.map_or("?".into(), |r| format!("{r:.0} MiB")),
        rss_ratio.map_or("?".into(), |r| format!("{r:.3}")),
        est.heap() / MIB,
        measured as f64 / MIB,
        state_bytes as f64 / MIB,
        est.parameters / MIB,
        tape_peak as f64 / MIB,
        est.tape / MIB,
    );
    let params = json!({
        "preset": cfg.preset,
        "scan": source,
        "points": est.points.0,
        "counted": est.points.1,
        "batch_scans": cfg.optim.batch_scans,
        "prefetch": cfg.data.prefetch,
        "parameters": state.model.num_parameters(),
        "estimate_mib": est.total() / MIB,
        "heap_estimate_mib": est.heap() / MIB,
        "estimate_parts_mib": {
            "parameters": est.parameters / MIB, "gradients": est.gradients / MIB, "optimiser": est.optimiser / MIB,
            "tape": est.tape / MIB, "samples": est.samples / MIB, "slack": est.slack() / MIB,
        },
        "measured_peak_heap_mib": measured as f64 / MIB,
        "heap_estimate_over_measured_heap": ratio,
        "estimate_over_measured_rss": rss_ratio,
        "state_after_init_mib": state_bytes as f64 / MIB,
        "one_sample_mib": one_sample as f64 / MIB,
        "one_scan_tape_peak_mib": tape_peak as f64 / MIB,
        "peak_rss_above_start_mib": rss,
    });
    let t = Timing { median_s: seconds, peak_extra_bytes: measured };
    Ok(vec![Measurement::new(&name, params, ctx.threads, t).items(2.0, "steps")])
}

//! `panoster bench` entries of the `train` crate (`train-step-tiny`, `train-step-paper`): time and memory of whole training steps (forward, losses,
//! backward, clipping, SGD update, exactly `train::step::train_step`) of the `tiny` and `paper` presets on an
//! 80k-point scan, and whether the live heap grows from step to step (it must not: the tape is consumed by
//! backward, so a step frees everything it made).
//!
//! The scan: the first real sample scan (`--data`, default `../shared/data/semantickitti-sample`) or a
//! synthetic one, cropped at 50 m and subsampled at dl_0 = 0.06 m for both presets (the tiny preset trains at
//! 0.2 m by default; here it runs on the same 80k points as paper), capped at 80,000 by the random-subset rule.

use super::{time_it, Ctx, Entry, Measurement};
use crate::alloc_stats;
use model::Network;
use rand::SeedableRng;
use serde_json::json;
use train::config::TrainConfig;
use train::data::{build_sample, prepare, DatasetStats, RawScan, Sample};
use train::state::TrainState;

/// This crate's entries.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "train-step-tiny", group: "train", run: tiny },
        Entry { name: "train-step-paper", group: "train", run: paper },
    ]
}

/// Peak resident set size of the process since the last [`reset_peak_rss`], bytes (Linux; None elsewhere).
pub(super) fn peak_rss() -> Option<usize> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets the kernel's peak-RSS counter (writing 5 to `/proc/self/clear_refs`).
pub(super) fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The scan the bench entries run on: the first labelled scan of `--data`, else a simulated one.
pub(super) fn bench_scan(ctx: &Ctx) -> Result<(RawScan, &'static str), String> {
    if let Some(root) = &ctx.data {
        let scans = eval::kitti::list_scans(root, &[0]).map_err(|e| e.to_string())?;
        if let Some(s) = scans.iter().find(|s| s.labels.is_file()) {
            return Ok((train::data::read_raw(s, true)?, "real sample 00/000000"));
        }
    }
    let (scan, labels) = train::synth::simulate_scan(1, &Default::default());
    Ok((RawScan { xyz: scan.xyz, remission: scan.remission, labels }, "synthetic seed 1"))
}

/// The benchmark input of `preset`: its config at dl_0 = 0.06 m, one augmented 80k-point sample, and
/// dataset statistics with unit class weights and the default neighbour limits.
pub(super) fn bench_setup(
    ctx: &Ctx,
    preset: &str,
) -> Result<(TrainConfig, Sample, DatasetStats, &'static str), String> {
    let mut cfg = TrainConfig::preset(model::config::Preset::from_name(preset).map_err(|e| e.to_string())?);
    cfg.model.first_dl = 0.06;
    let (raw, source) = bench_scan(ctx)?;
    let mut p = prepare::subsample_scan(&raw, cfg.data.crop_radius, cfg.model.first_dl, source)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    prepare::cap_points(&mut p, cfg.data.max_points, &mut rng);
    let limits = ops::pyramid::DEFAULT_LIMITS.to_vec();
    let pyramid = cfg.model.pyramid_config(limits.clone());
    let sample = build_sample(p, (0, 0), cfg.data.features, Some((&cfg.augment, &mut rng)), &pyramid)?;
    let stats = DatasetStats {
        key: String::new(),
        neighbor_limits: limits,
        class_counts: vec![1; 19],
        class_weights: vec![1.0; 19],
        scans: 1,
        mean_points: sample.len() as f64,
        unknown_ids: 0,
    };
    Ok((cfg, sample, stats, source))
}

fn run(ctx: &Ctx, preset: &str) -> Result<Vec<Measurement>, String> {
    let (cfg, sample, stats, source) = bench_setup(ctx, preset)?;
    let mut state: TrainState = TrainState::new(&cfg)?;
    // One untimed step first, so the optimiser's momentum buffers exist (they are part of the steady state).
    train::step::train_step(&mut state, &sample, &cfg, &stats).map_err(|e| e.to_string())?;
    let steps = ctx.repeat.clamp(1, if preset == "paper" { 2 } else { 5 });
    let mut live = Vec::with_capacity(steps);
    let rss_ok = reset_peak_rss();
    let base_rss = peak_rss();
    let mut rss_peak = 0usize;
    let quiet = Ctx { repeat: 1, warmup: 0, threads: ctx.threads, data: None };
    let mut timings = Vec::new();
    for _ in 0..steps {
        let t = time_it(&quiet, || train::step::train_step(&mut state, &sample, &cfg, &stats).map(|_| ()));
        live.push(alloc_stats::live_bytes());
        rss_peak = rss_peak.max(peak_rss().unwrap_or(0));
        timings.push(t);
    }
    timings.sort_by(|a, b| a.median_s.total_cmp(&b.median_s));
    let mut t = timings[timings.len() / 2];
    t.peak_extra_bytes = timings.iter().map(|t| t.peak_extra_bytes).max().unwrap_or(0);
    let growth = live.last().copied().unwrap_or(0) as i64 - live.first().copied().unwrap_or(0) as i64;
    let params = json!({
        "preset": preset,
        "points": sample.len(),
        "layers": sample.pyramid.sizes(),
        "scan": source,
        "cap_rule": "random subset to 80,000",
        "parameters": state.model.num_parameters(),
        "steps": steps,
        "peak_rss_mib": if rss_ok { Some(rss_peak as f64 / (1u64 << 20) as f64) } else { None },
        "rss_before_mib": base_rss.map(|b| b as f64 / (1u64 << 20) as f64),
        "live_heap_growth_bytes": growth,
        "live_heap_after_each_step_mib": live.iter().map(|&b| (b as f64 / (1u64 << 20) as f64 * 100.0).round() / 100.0).collect::<Vec<_>>(),
    });
    let name = if preset == "paper" { "train-step-paper" } else { "train-step-tiny" };
    Ok(vec![Measurement::new(name, params, ctx.threads, t).items(sample.len() as f64, "points")])
}

fn tiny(ctx: &Ctx) -> Result<Vec<Measurement>, String> {
    run(ctx, "tiny")
}

fn paper(ctx: &Ctx) -> Result<Vec<Measurement>, String> {
    run(ctx, "paper")
}

//! `panoster bench` entries of the `train` crate (`train-step-tiny`, `train-step-tiny-default`,
//! `train-step-paper`): time and memory of whole training steps (forward, losses, backward, clipping, SGD
//! update, exactly `train::step::train_step`) of the `tiny` and `paper` presets on an 80k-point scan, and
//! whether the live heap grows from step to step (it must not: the tape is consumed by backward, so a step
//! frees everything it made). Each step prints its breakdown (forward, losses, backward,
//! optimiser; system time, minor page faults and buffer-pool misses from getrusage and the pool), and with
//! `PANOSTER_OP_PROFILE=1` the per-op times of the tape.
//!
//! The scan: the first real sample scan (`--data`, default `../shared/data/semantickitti-sample`) or a
//! synthetic one, cropped at 50 m and subsampled at dl_0 = 0.06 m for both presets (the tiny preset trains at
//! 0.2 m by default; here it runs on the same 80k points as paper), capped at 80,000 by the random-subset rule.
//! `train-step-tiny-default` is the tiny preset at its own cell and cap: the step of the default run.

use crate::alloc_stats;
use crate::error::Result;
use crate::harness::{time_it, Ctx, Entry, Measurement, Run};
use crate::rss::{peak_rss, reset_peak_rss};
use crate::scan::bench_scan;
use model::Network;
use rand::SeedableRng;
use serde_json::json;
use train::config::TrainConfig;
use train::data::DatasetStats;
use train::kpconv::{build_sample, prepare, Sample};
use train::state::TrainState;

/// This crate's entries.
pub(crate) fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "train-step-tiny", group: "train", run: Run::Measure(tiny) },
        Entry { name: "train-step-tiny-default", group: "train", run: Run::Measure(tiny_default) },
        Entry { name: "train-step-paper", group: "train", run: Run::Measure(paper) },
    ]
}

/// The benchmark input of `preset`: its config at dl_0 = 0.06 m, one augmented 80k-point sample, and
/// dataset statistics with unit class weights and the default neighbour limits.
pub(super) fn bench_setup(ctx: &Ctx, preset: &str) -> Result<(TrainConfig, Sample, DatasetStats, String)> {
    bench_setup_at(ctx, preset, Some(0.06))
}

/// [`bench_setup`] at the first subsampling cell `first_dl`, or the preset's own when `None`.
fn bench_setup_at(
    ctx: &Ctx,
    preset: &str,
    first_dl: Option<f64>,
) -> Result<(TrainConfig, Sample, DatasetStats, String)> {
    let mut cfg = TrainConfig::preset(preset)?;
    if let (Some(dl), Some(m)) = (first_dl, cfg.model.kpconv_mut()) {
        m.first_dl = dl;
    }
    let (raw, source) = bench_scan(ctx.data.as_deref())?;
    let mut p = prepare::subsample_scan(&raw, cfg.data.crop_radius, cfg.kpconv()?.first_dl, &source)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    prepare::cap_points(&mut p, cfg.data.max_points, &mut rng);
    let limits = ops::pyramid::DEFAULT_LIMITS.to_vec();
    let pyramid = cfg.kpconv()?.pyramid_config(limits.clone());
    let sample = build_sample(p, (0, 0), cfg.data.features, Some((&cfg.augment, &mut rng)), &pyramid)?;
    let stats = DatasetStats::uniform(limits, sample.len() as f64);
    Ok((cfg, sample, stats, source))
}

/// System CPU seconds and minor page faults of this process so far (getrusage; None where it fails).
fn rusage() -> Option<(f64, u64)> {
    // SAFETY: getrusage writes one plain struct that we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return None;
    }
    Some((ru.ru_stime.tv_sec as f64 + ru.ru_stime.tv_usec as f64 * 1e-6, ru.ru_minflt as u64))
}

/// The breakdown of one timed step.
struct StepBreakdown {
    seconds: f64,
    phases: train::step_phases::PhaseTimes,
    system_s: Option<f64>,
    minor_faults: Option<u64>,
    pool_misses: u64,
}

impl StepBreakdown {
    fn to_json(&self) -> serde_json::Value {
        let p = &self.phases;
        json!({
            "step_s": self.seconds,
            "forward_s": p.forward_s,
            "losses_s": p.losses_s,
            "backward_s": p.backward_s,
            "optimiser_s": p.optimiser_s,
            "system_s": self.system_s,
            "minor_faults": self.minor_faults,
            "pool_misses": self.pool_misses,
        })
    }

    fn line(&self, name: &str, i: usize) -> String {
        let p = &self.phases;
        let opt = |v: Option<String>| v.unwrap_or_else(|| "?".into());
        format!(
            "{name} step {i}: {:.2} s = forward {:.2} + losses {:.2} + backward {:.2} + optimiser {:.2} \
             (backward/forward {:.2}); system {} s, minor faults {}, pool misses {}",
            self.seconds,
            p.forward_s,
            p.losses_s,
            p.backward_s,
            p.optimiser_s,
            p.backward_s / p.forward_s,
            opt(self.system_s.map(|s| format!("{s:.2}"))),
            opt(self.minor_faults.map(|f| f.to_string())),
            self.pool_misses
        )
    }
}

/// The per-op totals of the tape's timer over `steps` steps, slowest backward first, as JSON (and printed).
pub(super) fn op_profile_json(name: &str, steps: usize) -> serde_json::Value {
    let p = autograd::op_profile::take();
    let mut ops: Vec<&'static str> = p.forward.keys().chain(p.backward.keys()).copied().collect();
    ops.sort_unstable();
    ops.dedup();
    let per = |m: &std::collections::HashMap<&'static str, autograd::op_profile::OpTime>, op| {
        m.get(op).map_or((0, 0.0), |t| (t.calls, t.seconds / steps as f64))
    };
    let mut rows: Vec<(&str, u64, f64, f64)> = ops
        .iter()
        .map(|op| {
            let (calls, f) = per(&p.forward, op);
            (*op, calls / steps as u64, f, per(&p.backward, op).1)
        })
        .collect();
    rows.sort_by(|a, b| b.3.total_cmp(&a.3));
    println!("{name} per op, seconds per step (forward: time since the previous op; backward: its closure):");
    for (op, calls, f, b) in &rows {
        println!("  {op:<28} calls {calls:>5}  forward {f:>7.3}  backward {b:>7.3}");
    }
    let mut sections: Vec<(&str, f64)> = p.sections.iter().map(|(k, t)| (*k, t.seconds / steps as f64)).collect();
    sections.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (part, s) in &sections {
        println!("  part {part:<23} {s:>7.3}");
    }
    json!({
        "ops": rows.iter().map(|(op, calls, f, b)| json!({"op": op, "calls": calls, "forward_s": f, "backward_s": b})).collect::<Vec<_>>(),
        "parts": sections.iter().map(|(part, s)| json!({"part": part, "seconds": s})).collect::<Vec<_>>(),
    })
}

fn run(ctx: &Ctx, name: &str, preset: &str, first_dl: Option<f64>) -> Result<Vec<Measurement>> {
    let (cfg, sample, stats, source) = bench_setup_at(ctx, preset, first_dl)?;
    let mut state: TrainState = TrainState::new(&cfg)?;
    // One untimed step first, so the optimiser's momentum buffers exist (they are part of the steady state).
    train::step::train_step(&mut state, &sample, &cfg, &stats)?;
    let steps = ctx.repeat.clamp(1, if preset == "paper" { 2 } else { 5 });
    let mut live = Vec::with_capacity(steps);
    let rss_ok = reset_peak_rss();
    let base_rss = peak_rss();
    let mut rss_peak = 0usize;
    let quiet = Ctx { repeat: 1, warmup: 0, threads: ctx.threads, data: None };
    let mut timings = Vec::new();
    let mut breakdown = Vec::with_capacity(steps);
    train::step_phases::take();
    autograd::op_profile::take();
    for i in 0..steps {
        let (before, misses) = (rusage(), autograd::buffer_pool::pool_stats().misses);
        let t = time_it(&quiet, || train::step::train_step(&mut state, &sample, &cfg, &stats).map(|_| ()));
        let after = rusage();
        let delta = before.zip(after);
        let b = StepBreakdown {
            seconds: t.median_s,
            phases: train::step_phases::take(),
            system_s: delta.map(|(b, a)| a.0 - b.0),
            minor_faults: delta.map(|(b, a)| a.1 - b.1),
            pool_misses: autograd::buffer_pool::pool_stats().misses - misses,
        };
        println!("{}", b.line(name, i + 2));
        breakdown.push(b);
        live.push(alloc_stats::live_bytes());
        rss_peak = rss_peak.max(peak_rss().unwrap_or(0));
        timings.push(t);
    }
    let profile = autograd::op_profile::enabled().then(|| op_profile_json(name, steps));
    let median = {
        let mut order: Vec<usize> = (0..steps).collect();
        order.sort_by(|&a, &b| breakdown[a].seconds.total_cmp(&breakdown[b].seconds));
        &breakdown[order[steps / 2]]
    };
    timings.sort_by(|a, b| a.median_s.total_cmp(&b.median_s));
    let mut t = timings[timings.len() / 2];
    t.peak_extra_bytes = timings.iter().map(|t| t.peak_extra_bytes).max().unwrap_or(0);
    let growth = live.last().copied().unwrap_or(0) as i64 - live.first().copied().unwrap_or(0) as i64;
    let pool = autograd::buffer_pool::pool_stats();
    let mut params = json!({
        "preset": preset,
        "first_dl": cfg.kpconv()?.first_dl,
        "points": sample.len(),
        "layers": sample.geometry.sizes(),
        "scan": source,
        "cap_rule": "random subset to 80,000",
        "parameters": state.model.num_parameters(),
        "steps": steps,
        "peak_rss_mib": if rss_ok { Some(rss_peak as f64 / (1u64 << 20) as f64) } else { None },
        "rss_before_mib": base_rss.map(|b| b as f64 / (1u64 << 20) as f64),
        "live_heap_growth_bytes": growth,
        "live_heap_after_each_step_mib": live.iter().map(|&b| (b as f64 / (1u64 << 20) as f64 * 100.0).round() / 100.0).collect::<Vec<_>>(),
        "breakdown": median.to_json(),
        "breakdown_each_step": breakdown.iter().map(StepBreakdown::to_json).collect::<Vec<_>>(),
        "pool_mapped_mib": pool.mapped_bytes as f64 / (1u64 << 20) as f64,
        "pool_peak_live_mib": pool.peak_live_bytes as f64 / (1u64 << 20) as f64,
    });
    if let Some(p) = profile {
        params["op_profile"] = p;
    }
    Ok(vec![Measurement::new(name, params, ctx.threads, t).items(sample.len() as f64, "points")])
}

fn tiny(ctx: &Ctx) -> Result<Vec<Measurement>> {
    run(ctx, "train-step-tiny", "tiny", Some(0.06))
}

/// The step the default `panoster train` run is made of: the tiny preset at its own subsampling cell.
fn tiny_default(ctx: &Ctx) -> Result<Vec<Measurement>> {
    run(ctx, "train-step-tiny-default", "tiny", None)
}

fn paper(ctx: &Ctx) -> Result<Vec<Measurement>> {
    run(ctx, "train-step-paper", "paper", Some(0.06))
}

//! `panoster bench` entries of PanosterS: `forward-salsanext` / `train-step-salsanext` (a freshly
//! initialised paper-size PanosterS on a 64 x 2048 projection of the bench scan; `-tiny-s` variants on the
//! tiny preset). The group `salsanext` also holds the image ops of `crate::image_cases`
//! (`conv2d-salsanext`, ...). `scripts/salsanext_torch_bench.py` measures the same in PyTorch.

use crate::error::Result;
use crate::harness::{time_it, Ctx, Entry, Measurement, Run};
use crate::rss::{peak_rss, reset_peak_rss};
use model::{Network, PanosterS};
use serde_json::json;
use train::config::TrainConfig;
use train::range::sample::{range_sample, RangeSample};
use train::state::TrainState;

/// This file's entries.
pub(crate) fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "forward-salsanext", group: "salsanext", run: Run::Measure(|c| forward_entry(c, "paper-s")) },
        Entry { name: "train-step-salsanext", group: "salsanext", run: Run::Measure(|c| step_entry(c, "paper-s")) },
        Entry { name: "forward-tiny-s", group: "salsanext", run: Run::Measure(|c| forward_entry(c, "tiny-s")) },
        Entry { name: "train-step-tiny-s", group: "salsanext", run: Run::Measure(|c| step_entry(c, "tiny-s")) },
    ]
}

fn setup(ctx: &Ctx, preset: &str) -> Result<(TrainConfig, RangeSample, String)> {
    let cfg = TrainConfig::preset(preset)?;
    let (raw, source) = crate::scan::bench_scan(ctx.data.as_deref())?;
    let sample = range_sample(&raw, &cfg, None, (0, 0))?;
    Ok((cfg, sample, source))
}

fn forward_entry(ctx: &Ctx, preset: &str) -> Result<Vec<Measurement>> {
    let (cfg, sample, source) = setup(ctx, preset)?;
    let model = PanosterS::<f32>::new(cfg.salsanext()?, cfg.run.seed)?;
    let forward = || {
        let _g = autograd::no_grad();
        model.forward(None, &sample.image.input, model::Mode::Eval, None).map(|o| o.sem_logits.value().clone())
    };
    forward()?;
    let rss_ok = reset_peak_rss();
    let t = time_it(ctx, || forward().unwrap());
    let name = if preset == "paper-s" { "forward-salsanext" } else { "forward-tiny-s" };
    let params = json!({
        "preset": preset, "image": [cfg.salsanext()?.height, cfg.salsanext()?.width], "scan": source,
        "valid_pixels": sample.valid.len(), "parameters": model.num_parameters(),
        "peak_rss_mib": if rss_ok { peak_rss().map(|b| b as f64 / (1u64 << 20) as f64) } else { None },
    });
    Ok(vec![Measurement::new(name, params, ctx.threads, t).items(1.0, "scans")])
}

fn step_entry(ctx: &Ctx, preset: &str) -> Result<Vec<Measurement>> {
    let (cfg, sample, source) = setup(ctx, preset)?;
    let mut state = TrainState::<PanosterS<f32>>::new(&cfg)?;
    let stats = train::data::DatasetStats::uniform(Vec::new(), sample.valid.len() as f64);
    let step = |state: &mut TrainState<PanosterS<f32>>| train::step::train_step(state, &sample, &cfg, &stats);
    // One untimed step: the optimiser's momentum buffers are part of the steady state.
    step(&mut state)?;
    let rss_ok = reset_peak_rss();
    let t = time_it(ctx, || step(&mut state).map(|_| ()).unwrap());
    let name = if preset == "paper-s" { "train-step-salsanext" } else { "train-step-tiny-s" };
    let params = json!({
        "preset": preset, "image": [cfg.salsanext()?.height, cfg.salsanext()?.width], "scan": source,
        "valid_pixels": sample.valid.len(), "parameters": state.model.num_parameters(),
        "includes": "forward, Panoster loss over valid pixels, backward, clipping, SGD update",
        "peak_rss_mib": if rss_ok { peak_rss().map(|b| b as f64 / (1u64 << 20) as f64) } else { None },
    });
    Ok(vec![Measurement::new(name, params, ctx.threads, t).items(1.0, "scans")])
}

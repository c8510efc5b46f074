//! `panoster bench` entries of the `model` crate: `forward-paper` and `forward-tiny`, one inference forward
//! pass (no tape, evaluation-mode batch norm, both heads' logits) of a freshly initialised PanosterK on the
//! same 80k-point scan as the `train-step-*` entries, with its time, peak extra heap and peak resident
//! memory (and, with `PANOSTER_OP_PROFILE=1`, the seconds of each op per pass); `predict-paper` and
//! `predict-tiny`, the same network's panoptic labels as `panoster infer` makes them
//! (`PanosterK::predict_panoptic`: the same labels, less work), with the share of thing points, on which
//! the instance branch's last step runs (a fresh network's classes are near random: about 8 of 19 things).

use super::train::{bench_setup, op_profile_json};
use crate::error::{BenchError, Result};
use crate::harness::{time_it, Ctx, Entry, Measurement, Run};
use crate::rss::{peak_rss, reset_peak_rss};
use model::Network;
use serde_json::json;

/// This crate's entries.
pub(crate) fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "forward-tiny", group: "model", run: Run::Measure(|c| run(c, "tiny", Pass::Logits)) },
        Entry { name: "forward-paper", group: "model", run: Run::Measure(|c| run(c, "paper", Pass::Logits)) },
        Entry { name: "predict-tiny", group: "model", run: Run::Measure(|c| run(c, "tiny", Pass::Labels)) },
        Entry { name: "predict-paper", group: "model", run: Run::Measure(|c| run(c, "paper", Pass::Labels)) },
    ]
}

/// What a timed pass makes.
#[derive(Clone, Copy, PartialEq)]
enum Pass {
    /// Both heads' logits on every point (`PanosterK::forward`).
    Logits,
    /// The panoptic labels (`PanosterK::predict_panoptic`).
    Labels,
}

fn run(ctx: &Ctx, preset: &str, pass: Pass) -> Result<Vec<Measurement>> {
    let (cfg, sample, _, source) = bench_setup(ctx, preset)?;
    // The network a training run starts from (same seed), without the optimiser state a step needs.
    let model = &model::PanosterK::<f32>::new(cfg.kpconv()?, cfg.run.seed)?;
    let things = std::cell::Cell::new(0usize);
    let forward = || -> autograd::Result<()> {
        if pass == Pass::Labels {
            let p = model.predict_panoptic(&sample.geometry, &sample.features)?;
            things.set(p.instance.iter().filter(|&&i| i > 0).count());
            return Ok(());
        }
        let _g = autograd::no_grad();
        model.forward(None, &sample.geometry, &sample.features, model::Mode::Eval).map(|_| ())
    };
    // One untimed pass: faer's per-thread workspaces and the pools are set up on first use.
    forward()?;
    let rss_ok = reset_peak_rss();
    autograd::op_profile::take();
    let mut failed = None;
    let t = time_it(ctx, || {
        if let Err(e) = forward() {
            failed = Some(e);
        }
    });
    if let Some(e) = failed {
        return Err(BenchError::within(format!("forward-{preset}"), e));
    }
    let name = match pass {
        Pass::Logits => format!("forward-{preset}"),
        Pass::Labels => format!("predict-{preset}"),
    };
    let passes = ctx.warmup + ctx.repeat.max(1);
    let profile = autograd::op_profile::enabled().then(|| op_profile_json(&name, passes));
    let mut params = json!({
        "preset": preset,
        "points": sample.len(),
        "layers": sample.geometry.sizes(),
        "scan": source,
        "parameters": model.num_parameters(),
        "peak_rss_mib": if rss_ok { peak_rss().map(|b| b as f64 / (1u64 << 20) as f64) } else { None },
    });
    if pass == Pass::Labels {
        params["thing_points"] = json!(things.get());
    }
    if let Some(p) = profile {
        params["op_profile"] = p;
    }
    Ok(vec![Measurement::new(&name, params, ctx.threads, t).items(sample.len() as f64, "points")])
}

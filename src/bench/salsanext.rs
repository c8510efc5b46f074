//! `panoster bench` entries of PanosterS: `conv2d-salsanext` (forward + backward of the image
//! convolution at SalsaNext's layer sizes), and `forward-salsanext` / `train-step-salsanext` (a freshly
//! initialised paper-size PanosterS on a 64 x 2048 projection of the bench scan; `-tiny-s` variants on the
//! tiny preset). `scripts/salsanext_torch_bench.py` measures the same in PyTorch.

use super::train::{peak_rss, reset_peak_rss};
use super::{time_it, Ctx, Entry, Measurement};
use crate::error::Result;
use autograd::gradcheck::uniform;
use autograd::{Tape, Tensor};
use model::{Network, PanosterS};
use ops::image::conv2d;
use serde_json::json;
use train::config::TrainConfig;
use train::range::sample::{range_sample, RangeSample};
use train::state::TrainState;

/// This file's entries.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "conv2d-salsanext", group: "salsanext", run: conv_entry },
        Entry { name: "forward-salsanext", group: "salsanext", run: |c| forward_entry(c, "paper-s") },
        Entry { name: "train-step-salsanext", group: "salsanext", run: |c| step_entry(c, "paper-s") },
        Entry { name: "forward-tiny-s", group: "salsanext", run: |c| forward_entry(c, "tiny-s") },
        Entry { name: "train-step-tiny-s", group: "salsanext", run: |c| step_entry(c, "tiny-s") },
    ]
}

fn conv_entry(ctx: &Ctx) -> Result<Vec<Measurement>> {
    let mut out = Vec::new();
    for (i, (name, h, w, cin, cout, spec)) in ops::image::bench_cases::salsanext_conv_cases().into_iter().enumerate() {
        let x: Tensor<f32> = uniform(&[h, w, cin], -1.0, 1.0, i as u64).cast();
        let wt: Tensor<f32> = uniform(&[spec.weight_rows(cin), cout], -0.1, 0.1, 100 + i as u64).cast();
        let b: Tensor<f32> = Tensor::zeros(&[cout]);
        let run = || -> Result<()> {
            let tape = Tape::new();
            let (xv, wv, bv) = (tape.leaf(x.clone()), tape.leaf(wt.clone()), tape.leaf(b.clone()));
            let y = conv2d(&xv, &wv, Some(&bv), spec)?;
            tape.backward(&y.sum())?;
            Ok(())
        };
        run()?;
        let t = time_it(ctx, || run().unwrap());
        let fma = (h * w * spec.weight_rows(cin) * cout) as f64;
        out.push(
            Measurement::new(
                "conv2d-salsanext",
                json!({"case": name, "h": h, "w": w, "cin": cin, "cout": cout, "kernel": spec.kh, "dilation": spec.dilation, "includes": "forward + input, weight, bias gradients"}),
                ctx.threads,
                t,
            )
            .flops(3.0 * 2.0 * fma),
        );
    }
    Ok(out)
}

fn setup(ctx: &Ctx, preset: &str) -> Result<(TrainConfig, RangeSample, &'static str)> {
    let cfg = TrainConfig::preset(model::config::Preset::from_name(preset)?);
    let (raw, source) = super::train::bench_scan(ctx)?;
    let sample = range_sample(&raw, &cfg, None, (0, 0))?;
    Ok((cfg, sample, source))
}

fn forward_entry(ctx: &Ctx, preset: &str) -> Result<Vec<Measurement>> {
    let (cfg, sample, source) = setup(ctx, preset)?;
    let model = PanosterS::<f32>::new(&cfg.salsanext, cfg.run.seed)?;
    let forward = || {
        let _g = autograd::no_grad();
        model.forward(None, &sample.image.input, model::Mode::Eval, None).map(|o| o.sem_logits.value().clone())
    };
    forward()?;
    let rss_ok = reset_peak_rss();
    let t = time_it(ctx, || forward().unwrap());
    let name = if preset == "paper-s" { "forward-salsanext" } else { "forward-tiny-s" };
    let params = json!({
        "preset": preset, "image": [cfg.salsanext.height, cfg.salsanext.width], "scan": source,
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
        "preset": preset, "image": [cfg.salsanext.height, cfg.salsanext.width], "scan": source,
        "valid_pixels": sample.valid.len(), "parameters": state.model.num_parameters(),
        "includes": "forward, Panoster loss over valid pixels, backward, clipping, SGD update",
        "peak_rss_mib": if rss_ok { peak_rss().map(|b| b as f64 / (1u64 << 20) as f64) } else { None },
    });
    Ok(vec![Measurement::new(name, params, ctx.threads, t).items(1.0, "scans")])
}

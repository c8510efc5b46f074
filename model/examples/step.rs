//! Times one forward pass and one training step (forward, loss, backward) of a preset on a real scan and
//! reports the peak resident memory. Measurement aid for the `panoster bench` entries, not a test.
//!
//! `cargo run --release -p model --example step -- [paper|tiny] [SCAN.bin] [REPEATS] [MAX_RADIUS_M]`

use autograd::Tape;
use model::loss::{panoster_loss, LossConfig, ScanTargets, SmallInstanceRule, NUM_CLASSES};
use model::{Mode, PanosterConfig, PanosterK};
use std::time::Instant;

fn peak_rss_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset = args.get(1).map_or("tiny", String::as_str);
    let scan = args
        .get(2)
        .cloned()
        .unwrap_or_else(|| "../shared/data/semantickitti-sample/sequences/00/velodyne/000000.bin".into());
    let repeats: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let radius: f32 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(50.0);
    let mut cfg = PanosterConfig::preset(preset).unwrap();
    // Experiments: PANOSTER_FIRST_FEATURES / PANOSTER_HEAD_FEATURES override the preset's widths.
    if let Some(f) = std::env::var("PANOSTER_FIRST_FEATURES").ok().and_then(|v| v.parse().ok()) {
        cfg.first_features = f;
    }
    if let Some(f) = std::env::var("PANOSTER_HEAD_FEATURES").ok().and_then(|v| v.parse().ok()) {
        cfg.head_features = f;
    }
    let raw: Vec<[f32; 3]> = ops::bench_inputs::read_velodyne_xyz(std::path::Path::new(&scan))
        .unwrap()
        .into_iter()
        .filter(|p| p[0] * p[0] + p[1] * p[1] < radius * radius)
        .collect();
    if let Some(dl) = std::env::var("PANOSTER_FIRST_DL").ok().and_then(|v| v.parse().ok()) {
        cfg.first_dl = dl;
    }
    let pts = ops::grid_subsample_points(&raw, cfg.first_dl as f32).unwrap();
    let pcfg = cfg.model.pyramid_config(vec![1; cfg.layers()]);
    let limits = ops::calibrate_neighbor_limits(std::slice::from_ref(&pts), &pcfg, 0.9).unwrap();
    let t = Instant::now();
    let pyr = ops::Pyramid::build(pts, &cfg.model.pyramid_config(limits.clone())).unwrap();
    println!(
        "{preset}: {} params, layers {:?}, limits {limits:?}, pyramid {:.3} s",
        cfg.parameter_count(),
        pyr.sizes(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let net = PanosterK::<f32>::new(&cfg, 0).unwrap();
    println!("network built in {:.3} s (includes the unit kernel disposition)", t.elapsed().as_secs_f64());
    let p0 = &pyr.points[0];
    let feats = autograd::Tensor::new(p0.iter().flat_map(|p| [1.0, p[2]]).collect(), &[p0.len(), 2]).unwrap();
    // Synthetic labels: ground is road, everything above 0.5 m in 4 m cells is a car object.
    let ids: Vec<u32> = p0.iter().map(|p| if p[2] < -1.5 { 9 } else { 1 }).collect();
    let labels: Vec<u32> = p0
        .iter()
        .map(|p| 10 | ((((p[0] / 4.0).floor() as i32 & 63) * 64 + ((p[1] / 4.0).floor() as i32 & 63)) as u32) << 16)
        .collect();
    let targets = ScanTargets::new(&ids, &labels, &[1.0; NUM_CLASSES], SmallInstanceRule::default()).unwrap();
    println!("{} objects, rss after setup {:.0} MB", targets.objects.len(), peak_rss_mb());
    for r in 0..repeats {
        let t = Instant::now();
        {
            let _g = autograd::no_grad();
            let out = net.forward(None, &pyr, &feats, Mode::Eval).unwrap();
            assert!(out.sem_logits.value().all_finite());
        }
        let fwd = t.elapsed().as_secs_f64();
        if r == 0 {
            println!("peak rss after an inference forward: {:.0} MB", peak_rss_mb());
        }
        let t = Instant::now();
        let tape = Tape::new();
        let out = net.forward(Some(&tape), &pyr, &feats, Mode::Train).unwrap();
        let t_fwd = t.elapsed().as_secs_f64();
        let loss = panoster_loss(&out.sem_logits, &out.inst_logits, &targets, &LossConfig::default()).unwrap();
        let t_loss = t.elapsed().as_secs_f64();
        let g = tape.backward(&loss.total).unwrap();
        let grads = out.params.gradients(net.params(), &g);
        let step = t.elapsed().as_secs_f64();
        println!(
            "run {r}: inference forward {fwd:.3} s; train step {step:.3} s (forward {t_fwd:.3}, loss {:.3}, backward {:.3}); loss {:.4}; {} grads; peak rss {:.0} MB",
            t_loss - t_fwd,
            step - t_loss,
            loss.total.value().data()[0],
            grads.len(),
            peak_rss_mb()
        );
    }
}

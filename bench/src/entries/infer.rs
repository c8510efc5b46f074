//! `panoster bench infer-real`: `panoster infer`'s whole pipeline (read, crop and subsample, neighbours,
//! forward, fusion, back to every point, write) on the real scans of sequence 00 of `--data`, with each
//! stage's milliseconds per scan: the profile of real-time inference in one command.
//!
//! The network is the checkpoint `PANOSTER_CHECKPOINT` names (a trained `best.safetensors`), else a freshly
//! initialised `tiny` whose neighbour limits are calibrated on those scans (the same work per scan; its
//! instance ids, and so the post-processing's work, differ from a trained model's).

use crate::error::{BenchError, Result};
use crate::harness::{Ctx, Entry, Measurement, Run, Timing};
use kitti::TempDir;
use serde_json::{json, Map, Value};
use std::path::PathBuf;
use train::config::TrainConfig;
use train::infer::{run_loaded, InferOptions, InferOutcome};
use train::network::TrainNetwork;
use train::state::TrainState;

/// This crate's entries.
pub(crate) fn entries() -> Vec<Entry> {
    vec![Entry { name: "infer-real", group: "infer", run: Run::Measure(infer_real) }]
}

/// The checkpoint to time and what it is.
fn checkpoint(root: &std::path::Path) -> Result<(train::checkpoint::Checkpoint, String)> {
    if let Some(p) = std::env::var_os("PANOSTER_CHECKPOINT") {
        let p = PathBuf::from(p);
        return Ok((train::checkpoint::load(&p)?, p.display().to_string()));
    }
    let cfg = TrainConfig::preset("tiny")?;
    let (scans, _) = train::data::labeled_scans(root, "00")?;
    let stats = model::PanosterK::<f32>::dataset_stats(root, &scans, &cfg, false)?;
    let c = TrainState::<model::PanosterK<f32>>::new(&cfg)?.to_checkpoint(&cfg, &stats, None)?;
    Ok((c, "a freshly initialised 'tiny' (set PANOSTER_CHECKPOINT to time a trained one)".into()))
}

fn infer_real(ctx: &Ctx) -> Result<Vec<Measurement>> {
    let root = ctx.data.clone().ok_or_else(|| {
        BenchError::Usage("infer-real needs real scans: --data ROOT (SemanticKITTI layout, sequence 00)".into())
    })?;
    let (ckpt, what) = checkpoint(&root)?;
    let out = TempDir::new("bench-infer")?;
    let opts = InferOptions {
        checkpoint: PathBuf::from(&what),
        data: root.clone(),
        split: "00".into(),
        out: out.to_path_buf(),
        post: false,
        progress: false,
    };
    let once = || run_loaded(ckpt.clone(), &opts).map_err(|e| BenchError::within("infer-real", e));
    for _ in 0..ctx.warmup {
        once()?;
    }
    let runs: Vec<InferOutcome> = (0..ctx.repeat.max(1)).map(|_| once()).collect::<Result<_>>()?;
    let scans = runs[0].scans;
    let median = |f: &dyn Fn(&InferOutcome) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let n = scans.max(1) as f64;
    let mut stages = Map::new();
    for (k, (name, _)) in runs[0].stages.named().iter().enumerate() {
        let ms = median(&|o: &InferOutcome| o.stages.named()[k].1 * 1e3 / n);
        stages.insert(format!("{name}_ms"), Value::from((ms * 10.0).round() / 10.0));
    }
    let params = json!({
        "checkpoint": what,
        "scans": scans,
        "points": runs[0].points,
        "scan_ms_per_stage": stages,
        "stages_sum_ms": (median(&|o: &InferOutcome| o.stages.total_s()) * 1e3 / n * 10.0).round() / 10.0,
    });
    let timing = Timing { median_s: median(&|o: &InferOutcome| o.seconds), peak_extra_bytes: 0 };
    Ok(vec![Measurement::new("infer-real", params, ctx.threads, timing).items(scans as f64, "scans")])
}

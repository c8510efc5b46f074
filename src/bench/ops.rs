//! `panoster bench` entries of the `ops` crate: grid subsampling and the pyramid build of a real scan, and
//! the KPConv forward and forward+backward at N = 80,000, H = 25, K = 15, C = 64 and 128.
//!
//! The scan is the first of `--data` (`sequences/00/velodyne/000000.bin`), or a synthetic one. With the
//! environment variable `PANOSTER_TORCH_INPUTS=.../cloud_N80000_H25.npz` (from `kpconv_torch_bench.py
//! --save-inputs DIR`) the KPConv entries also run on exactly the PyTorch reference's neighbour lists.

use super::{time_it, Ctx, Entry, Measurement};
use crate::error::{CliError, Result};
use bench_cases::{scan_or_synthetic, KpConvCase};
use ops::kpconv::kpconv_nonzero_influences;
use ops::{grid_subsample, kpconv_forward, kpconv_grad_features, kpconv_grad_weights, Pyramid, PyramidConfig};
use serde_json::json;
use std::path::PathBuf;

/// This crate's entries.
pub fn entries() -> Vec<Entry> {
    vec![
        Entry { name: "grid-subsample", group: "geometry", run: grid_subsample_entry },
        Entry { name: "pyramid", group: "geometry", run: pyramid_entry },
        Entry { name: "kpconv-fwd", group: "kpconv", run: |ctx| kpconv_entry(ctx, false) },
        Entry { name: "kpconv-fwd-bwd", group: "kpconv", run: |ctx| kpconv_entry(ctx, true) },
    ]
}

fn scan(ctx: &Ctx) -> Result<(Vec<[f32; 3]>, String)> {
    scan_or_synthetic(ctx.data.as_deref()).map_err(CliError::from)
}

fn grid_subsample_entry(ctx: &Ctx) -> Result<Vec<Measurement>> {
    let (raw, what) = scan(ctx)?;
    let dl = 0.06;
    let out = grid_subsample(&raw, &[], 0, None, dl)?;
    let t = time_it(ctx, || grid_subsample(&raw, &[], 0, None, dl).unwrap());
    Ok(vec![Measurement::new(
        "grid-subsample",
        json!({"scan": what, "n": raw.len(), "dl": dl, "n_out": out.points.len()}),
        ctx.threads,
        t,
    )
    .items(1.0, "scans")])
}

fn pyramid_entry(ctx: &Ctx) -> Result<Vec<Measurement>> {
    let (raw, what) = scan(ctx)?;
    let cfg = PyramidConfig::default();
    let build = || {
        let p0 = grid_subsample(&raw, &[], 0, None, cfg.first_dl)?.points;
        Pyramid::build(p0, &cfg)
    };
    let pyr = build()?;
    let t = time_it(ctx, || build().unwrap());
    Ok(vec![Measurement::new(
        "pyramid",
        json!({
            "scan": what, "n_raw": raw.len(), "layers": cfg.layers, "dl0": cfg.first_dl,
            "limits": cfg.neighbor_limits, "points_per_layer": pyr.sizes(),
            "includes": "grid subsampling at dl0 + layers + neighbors/pools/upsamples + inverse indices",
        }),
        ctx.threads,
        t,
    )
    .items(1.0, "scans")])
}

/// Dense flop model of `kpconv_torch_bench.py` (`flop_byte_model`), so GFLOP/s compare with its figures.
fn dense_flops(n: usize, h: usize, k: usize, cin: usize, cout: usize, bwd: bool) -> f64 {
    let (n, h, k, cin, cout) = (n as f64, h as f64, k as f64, cin as f64, cout as f64);
    let (infl, wsum, gemm) = (11.0 * n * k * h, 2.0 * n * k * h * cin, 2.0 * n * k * cin * cout);
    let fwd = infl + wsum + gemm;
    if bwd {
        fwd + 2.0 * gemm + wsum + n * h * cin
    } else {
        fwd
    }
}

fn kpconv_entry(ctx: &Ctx, bwd: bool) -> Result<Vec<Measurement>> {
    let (raw, what) = scan(ctx)?;
    let torch = std::env::var_os("PANOSTER_TORCH_INPUTS").map(PathBuf::from);
    let (n, h) = (80_000, 25);
    let mut rows = Vec::new();
    for c in [64, 128] {
        let mut cases = vec![(what.clone(), KpConvCase::from_scan(&raw, 0.06, n, h, c, c)?)];
        if let Some(p) = &torch {
            let case = KpConvCase::from_torch_npz(p, c, c)?;
            cases.push((format!("torch inputs {}", p.display()), case));
        }
        for (input, case) in cases {
            let g = case.geometry();
            let (x, w, r) = (&case.features, &case.weights, &case.grad_out);
            let nnz = kpconv_nonzero_influences(&g)?;
            let t = if bwd {
                time_it(ctx, || {
                    let y = kpconv_forward(&g, x, w, c, c).unwrap();
                    let gx = kpconv_grad_features(&g, w, r, c, c).unwrap();
                    let gw = kpconv_grad_weights(&g, x, r, c, c).unwrap();
                    (y, gx, gw)
                })
            } else {
                time_it(ctx, || kpconv_forward(&g, x, w, c, c).unwrap())
            };
            let np = case.points.len();
            let hh = case.neighbors.h();
            rows.push(
                Measurement::new(
                    if bwd { "kpconv-fwd-bwd" } else { "kpconv-fwd" },
                    json!({
                        "n": np, "h": hh, "k": case.kernel_points.len(), "cin": c, "cout": c,
                        "input": input, "fill": case.neighbors.fill_fraction(),
                        "influence_nonzero": nnz as f64 / (np * hh * case.kernel_points.len()) as f64,
                        "flops": "dense model of kpconv_torch_bench.py",
                    }),
                    ctx.threads,
                    t,
                )
                .flops(dense_flops(np, hh, case.kernel_points.len(), c, c, bwd)),
            );
        }
    }
    Ok(rows)
}

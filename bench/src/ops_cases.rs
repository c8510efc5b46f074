//! The point-cloud op benchmark cases: grid subsampling and the pyramid build of a real scan, and the
//! KPConv forward and forward+backward at N = 80,000, H = 25, K = 15, C = 64 and 128 (on the scan, and on
//! the PyTorch reference's saved cloud when [`Setup::torch_inputs`] is given); then PanosterS's 2-D ops
//! (`crate::image_cases`). Iterated by the criterion bench `cargo bench -p bench --bench ops` and by
//! `panoster bench`.

use crate::case::{Case, Output, Prepared, Setup, Size, Work};
use crate::scan::bench_scan;
use crate::{KpConvCase, Result};
use ops::kpconv::kpconv_nonzero_influences;
use ops::{grid_subsample, kpconv_forward, kpconv_grad_features, kpconv_grad_weights, Pyramid, PyramidConfig};

/// Every point-cloud and image op case, in the order both harnesses run them.
pub fn ops_cases() -> Vec<Case> {
    let mut cases = vec![
        Case { name: "grid-subsample", group: "geometry", criterion: (20, 5), prepare: grid_subsample_case },
        Case { name: "pyramid", group: "geometry", criterion: (20, 5), prepare: pyramid_case },
        Case { name: "kpconv-fwd", group: "kpconv", criterion: (10, 8), prepare: |s| kpconv_cases(s, false) },
        Case { name: "kpconv-fwd-bwd", group: "kpconv", criterion: (10, 8), prepare: |s| kpconv_cases(s, true) },
    ];
    cases.extend(crate::image_cases::image_cases());
    cases
}

/// The grid size of KPConv's first layer on SemanticKITTI, metres.
const FIRST_DL: f32 = 0.06;

/// The points of the bench scan of `setup` ([`bench_scan`]) at full size; every 16th point of the
/// simulated scan (about 7,000 points) at the tiny size.
fn scan(setup: &Setup) -> Result<(Vec<[f32; 3]>, String)> {
    match setup.size {
        Size::Full => bench_scan(setup.scan_root.as_deref()).map(|(raw, what)| (raw.xyz, what)),
        Size::Tiny => {
            let (raw, what) = bench_scan(None)?;
            Ok((raw.xyz.into_iter().step_by(16).collect(), format!("{what} / 16")))
        }
    }
}

fn grid_subsample_case(setup: &Setup) -> Result<Vec<Prepared>> {
    let (raw, what) = scan(setup)?;
    let n_out = grid_subsample(&raw, &[], 0, None, FIRST_DL)?.points.len();
    Ok(vec![Prepared {
        op: "grid-subsample",
        label: "grid_subsample".to_string(),
        params: vec![("scan", what.into()), ("n", raw.len().into()), ("dl", FIRST_DL.into()), ("n_out", n_out.into())],
        work: Work::Items(1.0, "scans"),
        run: Box::new(move || Ok(Box::new(grid_subsample(&raw, &[], 0, None, FIRST_DL)?) as Output)),
    }])
}

fn pyramid_case(setup: &Setup) -> Result<Vec<Prepared>> {
    let (raw, what) = scan(setup)?;
    let cfg = PyramidConfig::default();
    let build = move |raw: &[[f32; 3]], cfg: &PyramidConfig| -> Result<Pyramid> {
        let p0 = grid_subsample(raw, &[], 0, None, cfg.first_dl)?.points;
        Ok(Pyramid::build(p0, cfg)?)
    };
    let sizes = build(&raw, &cfg)?.sizes();
    let params = vec![
        ("scan", what.into()),
        ("n_raw", raw.len().into()),
        ("layers", cfg.layers.into()),
        ("dl0", cfg.first_dl.into()),
        ("limits", cfg.neighbor_limits.clone().into()),
        ("points_per_layer", sizes.into()),
        ("includes", "grid subsampling at dl0 + layers + neighbors/pools/upsamples + inverse indices".into()),
    ];
    Ok(vec![Prepared {
        op: "pyramid",
        label: "subsample+pyramid".to_string(),
        params,
        work: Work::Items(1.0, "scans"),
        run: Box::new(move || Ok(Box::new(build(&raw, &cfg)?) as Output)),
    }])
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

/// KPConv at C = 64 and 128 on the scan's first layer (and on the PyTorch reference's cloud), forward
/// only or forward with both gradients.
fn kpconv_cases(setup: &Setup, bwd: bool) -> Result<Vec<Prepared>> {
    let (raw, what) = scan(setup)?;
    let (n, h) = match setup.size {
        Size::Full => (80_000, 25),
        Size::Tiny => (256, 8),
    };
    let mut out = Vec::new();
    for c in [64, 128] {
        let mut inputs = vec![("scan", what.clone(), KpConvCase::from_scan(&raw, FIRST_DL, n, h, c, c)?)];
        if let Some(p) = &setup.torch_inputs {
            inputs.push((
                "torch-inputs",
                format!("torch inputs {}", p.display()),
                KpConvCase::from_torch_npz(p, c, c)?,
            ));
        }
        for (source, input, case) in inputs {
            let (np, hh, k) = (case.points.len(), case.neighbors.h(), case.kernel_points.len());
            let nnz = kpconv_nonzero_influences(&case.geometry())?;
            let params = vec![
                ("n", np.into()),
                ("h", hh.into()),
                ("k", k.into()),
                ("cin", c.into()),
                ("cout", c.into()),
                ("input", input.into()),
                ("fill", case.neighbors.fill_fraction().into()),
                ("influence_nonzero", (nnz as f64 / (np * hh * k) as f64).into()),
                ("flops", "dense model of kpconv_torch_bench.py".into()),
            ];
            let run = move || -> Result<Output> {
                let g = case.geometry();
                let (x, w, r) = (&case.features, &case.weights, &case.grad_out);
                let y = kpconv_forward(&g, x, w, c, c)?;
                if !bwd {
                    return Ok(Box::new(y));
                }
                let gx = kpconv_grad_features(&g, w, r, c, c)?;
                let gw = kpconv_grad_weights(&g, x, r, c, c)?;
                Ok(Box::new((y, gx, gw)))
            };
            out.push(Prepared {
                op: if bwd { "kpconv-fwd-bwd" } else { "kpconv-fwd" },
                label: format!("{source}/c{c}"),
                params,
                work: Work::Flops(dense_flops(np, hh, k, c, c, bwd)),
                run: Box::new(run),
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::Param;

    fn param(p: &Prepared, key: &str) -> Option<Param> {
        p.params.iter().find(|(k, _)| *k == key).map(|(_, v)| v.clone())
    }

    #[test]
    fn the_tiny_kpconv_case_has_the_tiny_sizes() {
        let p = kpconv_cases(&Setup::tiny(), true).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(param(&p[0], "n"), Some(Param::Count(256)));
        assert_eq!(param(&p[1], "cin"), Some(Param::Count(128)));
        assert_eq!(p[1].label, "scan/c128");
    }
}

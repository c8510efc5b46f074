//! criterion benches of the point-cloud ops: grid subsampling of a real scan, the pyramid build, and the
//! KPConv forward and forward+backward at N = 80,000, H = 25, K = 15, C = 64 and 128.
//!
//! The scan is `$PANOSTER_SAMPLE_DATA` (default `../shared/data/semantickitti-sample` from the repo root),
//! or a synthetic one. `PANOSTER_TORCH_INPUTS=cloud_N80000_H25.npz` (from `kpconv_torch_bench.py
//! --save-inputs DIR`) adds KPConv cases on exactly the PyTorch reference's neighbour lists.

use bench_cases::{scan_or_synthetic, KpConvCase};
use criterion::{criterion_group, criterion_main, Criterion};
use ops::{grid_subsample, kpconv_forward, kpconv_grad_features, kpconv_grad_weights, Pyramid, PyramidConfig};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

fn data_root() -> Option<PathBuf> {
    let p = std::env::var_os("PANOSTER_SAMPLE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/semantickitti-sample"));
    p.exists().then_some(p)
}

fn geometry(c: &mut Criterion) {
    let (raw, what) = scan_or_synthetic(data_root().as_deref()).unwrap();
    eprintln!("scan: {what} ({} points), {} threads", raw.len(), rayon::current_num_threads());
    let mut g = c.benchmark_group("geometry");
    g.sample_size(20).measurement_time(Duration::from_secs(5));
    g.bench_function("grid_subsample", |b| b.iter(|| grid_subsample(black_box(&raw), &[], 0, None, 0.06).unwrap()));
    let cfg = PyramidConfig::default();
    g.bench_function("subsample+pyramid", |b| {
        b.iter(|| {
            let p0 = grid_subsample(&raw, &[], 0, None, cfg.first_dl).unwrap().points;
            Pyramid::build(p0, &cfg).unwrap()
        })
    });
    g.finish();
}

/// A KPConv case built on first use, so that a filtered-out group costs nothing.
struct LazyCase<F: Fn() -> KpConvCase> {
    make: F,
    case: OnceLock<KpConvCase>,
}

impl<F: Fn() -> KpConvCase> LazyCase<F> {
    fn get(&self) -> &KpConvCase {
        self.case.get_or_init(&self.make)
    }
}

fn kpconv_cases(c: &mut Criterion, name: &str, ch: usize, make: impl Fn() -> KpConvCase) {
    let lazy = LazyCase { make, case: OnceLock::new() };
    let mut grp = c.benchmark_group(format!("kpconv/{name}/c{ch}"));
    grp.sample_size(10).measurement_time(Duration::from_secs(8));
    grp.bench_function("fwd", |b| {
        let case = lazy.get();
        let g = case.geometry();
        b.iter(|| kpconv_forward(&g, &case.features, &case.weights, ch, ch).unwrap())
    });
    grp.bench_function("fwd+bwd", |b| {
        let case = lazy.get();
        let g = case.geometry();
        b.iter(|| {
            let y = kpconv_forward(&g, &case.features, &case.weights, ch, ch).unwrap();
            let gx = kpconv_grad_features(&g, &case.weights, &case.grad_out, ch, ch).unwrap();
            let gw = kpconv_grad_weights(&g, &case.features, &case.grad_out, ch, ch).unwrap();
            (y, gx, gw)
        })
    });
    grp.finish();
}

fn kpconv(c: &mut Criterion) {
    let (raw, _) = scan_or_synthetic(data_root().as_deref()).unwrap();
    for ch in [64, 128] {
        kpconv_cases(c, "scan", ch, || KpConvCase::from_scan(&raw, 0.06, 80_000, 25, ch, ch).unwrap());
        if let Some(p) = std::env::var_os("PANOSTER_TORCH_INPUTS") {
            kpconv_cases(c, "torch-inputs", ch, || KpConvCase::from_torch_npz(Path::new(&p), ch, ch).unwrap());
        }
    }
}

criterion_group!(benches, geometry, kpconv);
criterion_main!(benches);

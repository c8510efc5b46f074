//! criterion benches of the point-cloud ops: grid subsampling of a real scan, the pyramid build, and the
//! KPConv forward and forward+backward at N = 80,000, H = 25, K = 15, C = 64 and 128; and of PanosterS's
//! 2-D ops at SalsaNext's layer sizes (`image/`: conv2d, avg_pool2d, pixel_shuffle, dropout2d, each
//! forward + backward).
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

/// Forward + backward of `op` on a random `[h, w, c]` image (the gradient of the sum of its output).
fn image_fwd_bwd(x: &autograd::Tensor<f32>, op: impl Fn(&autograd::Var<f32>) -> autograd::Var<f32>) {
    let tape = autograd::Tape::new();
    let y = op(&tape.leaf(x.clone()));
    tape.backward(&y.sum()).unwrap();
}

fn image(c: &mut Criterion) {
    use autograd::gradcheck::uniform;
    use ops::image::bench_cases::{salsanext_conv_cases, salsanext_image_cases};
    use ops::image::{avg_pool2d, conv2d, dropout2d, pixel_shuffle, PoolSpec};
    let mut g = c.benchmark_group("image");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for (i, (name, h, w, cin, cout, spec)) in salsanext_conv_cases().into_iter().enumerate() {
        let x: autograd::Tensor<f32> = uniform(&[h, w, cin], -1.0, 1.0, i as u64).cast();
        let wt: autograd::Tensor<f32> = uniform(&[spec.weight_rows(cin), cout], -0.1, 0.1, 100 + i as u64).cast();
        let bias = autograd::Tensor::<f32>::zeros(&[cout]);
        g.bench_function(format!("conv2d fwd+bwd {name}"), |b| {
            b.iter(|| {
                let tape = autograd::Tape::new();
                let (xv, wv, bv) = (tape.leaf(x.clone()), tape.leaf(wt.clone()), tape.leaf(bias.clone()));
                let y = conv2d(&xv, &wv, Some(&bv), spec).unwrap();
                tape.backward(&y.sum()).unwrap();
            })
        });
    }
    for (i, (name, h, w, ch)) in salsanext_image_cases().into_iter().enumerate() {
        let x: autograd::Tensor<f32> = uniform(&[h, w, ch], -1.0, 1.0, 50 + i as u64).cast();
        g.bench_function(format!("avg_pool2d 3x3/2 fwd+bwd {name}"), |b| {
            b.iter(|| image_fwd_bwd(&x, |v| avg_pool2d(v, PoolSpec::SALSANEXT).unwrap()))
        });
        g.bench_function(format!("pixel_shuffle x2 fwd+bwd {name}"), |b| {
            b.iter(|| image_fwd_bwd(&x, |v| pixel_shuffle(v, 2).unwrap()))
        });
        g.bench_function(format!("dropout2d 0.2 fwd+bwd {name}"), |b| {
            b.iter(|| image_fwd_bwd(&x, |v| dropout2d(v, 0.2, 7).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, geometry, kpconv, image);
criterion_main!(benches);

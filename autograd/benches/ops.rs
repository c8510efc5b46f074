//! criterion benches of the autograd ops at point-cloud sizes (`cargo bench -p autograd`).
//! Thread count: rayon's default (all cores, or `RAYON_NUM_THREADS`); it is printed in each group name.

use autograd::linalg::gemm;
use autograd::{Tape, Tensor, Var};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use std::time::Duration;

fn rand(shape: &[usize], seed: u64) -> Tensor<f32> {
    Tensor::rand_uniform(shape, -1.0, 1.0, &mut ChaCha8Rng::seed_from_u64(seed))
}

fn threads() -> usize {
    rayon::current_num_threads()
}

fn matmul(c: &mut Criterion) {
    let (n, kc, co) = (80_000usize, 960usize, 64usize);
    let a = rand(&[n, kc], 1);
    let w = rand(&[kc, co], 2);
    let dy = rand(&[n, co], 3);
    let mut g = c.benchmark_group(format!("matmul_f32_{}threads", threads()));
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.throughput(Throughput::Elements((2 * n * kc * co) as u64));
    let mut out = vec![0f32; n * co];
    g.bench_function("y=A*W 80000x960x64", |b| {
        b.iter(|| gemm(n, co, kc, a.data(), false, w.data(), false, &mut out, 1.0, false))
    });
    let mut dw = vec![0f32; kc * co];
    g.bench_function("dW=A^T*dY 960x80000x64", |b| {
        b.iter(|| gemm(kc, co, n, a.data(), true, dy.data(), false, &mut dw, 1.0, false))
    });
    let mut da = vec![0f32; n * kc];
    g.bench_function("dA=dY*W^T 80000x64x960", |b| {
        b.iter(|| gemm(n, kc, co, dy.data(), false, w.data(), true, &mut da, 1.0, false))
    });
    g.finish();
}

fn elementwise_softmax(c: &mut Criterion) {
    let (n, ch) = (80_000usize, 128usize);
    let x = rand(&[n, ch], 4);
    let bias = rand(&[ch], 5);
    let mut g = c.benchmark_group(format!("elementwise_f32_{}threads", threads()));
    g.sample_size(20);
    g.throughput(Throughput::Bytes((n * ch * 4) as u64));
    g.bench_function("add-bias+leaky_relu fwd+bwd 80000x128", |b| {
        b.iter(|| {
            let tape = Tape::new();
            let (xv, bv) = (tape.leaf(x.clone()), tape.leaf(bias.clone()));
            let y = xv.add(&bv).unwrap().leaky_relu(0.1);
            tape.backward_with(&y, Tensor::ones(&[n, ch])).unwrap()
        })
    });
    let logits = rand(&[n, 60], 6);
    g.bench_function("log_softmax fwd+bwd 80000x60", |b| {
        b.iter(|| {
            let tape = Tape::new();
            let xv = tape.leaf(logits.clone());
            let y = xv.log_softmax().unwrap();
            tape.backward_with(&y, Tensor::ones(&[n, 60])).unwrap()
        })
    });
    g.finish();
}

fn gather_scatter(c: &mut Criterion) {
    let (n, h, ch) = (80_000usize, 25usize, 64usize);
    let x = rand(&[n, ch], 7);
    let idx: Arc<[u32]> = (0..n * h).map(|i| ((i / h + (i % h) * 37) % n) as u32).collect::<Vec<_>>().into();
    let mut g = c.benchmark_group(format!("gather_f32_{}threads", threads()));
    g.sample_size(10);
    g.throughput(Throughput::Bytes((n * h * ch * 4) as u64));
    g.bench_function("gather_rows 80000x25 rows of 64", |b| {
        b.iter(|| Var::constant(x.clone()).gather_rows(&idx).unwrap())
    });
    let src = rand(&[n * h, ch], 8);
    g.bench_function("scatter_add_rows 2M rows of 64 into 80000", |b| {
        b.iter(|| Var::constant(src.clone()).scatter_add_rows(&idx, n).unwrap())
    });
    g.finish();
}

criterion_group!(benches, matmul, elementwise_softmax, gather_scatter);
criterion_main!(benches);

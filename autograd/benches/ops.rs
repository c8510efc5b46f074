//! criterion benches of the autograd ops at point-cloud sizes (`cargo bench -p autograd`): the case list
//! of `bench_cases::autograd_cases`, the same one `panoster bench matmul elementwise softmax gather` runs.
//! Thread count: rayon's default (all cores, or `RAYON_NUM_THREADS`); it is printed in each group name.

use bench_cases::autograd_cases::{autograd_cases, Size, Work};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::time::Duration;

fn all_cases(c: &mut Criterion) {
    for case in autograd_cases() {
        let mut g = c.benchmark_group(format!("{}_f32_{}threads", case.group, rayon::current_num_threads()));
        g.sample_size(10).measurement_time(Duration::from_secs(4));
        for mut p in (case.prepare)(Size::Full) {
            g.throughput(match p.work {
                Work::Flops(f) => Throughput::Elements(f as u64),
                Work::Bytes(b) => Throughput::Bytes(b as u64),
            });
            g.bench_function(p.label.as_str(), |b| b.iter(|| (p.run)().unwrap()));
        }
        g.finish();
    }
}

criterion_group!(benches, all_cases);
criterion_main!(benches);

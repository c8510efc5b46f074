//! criterion benches of the autograd ops at point-cloud sizes (`cargo bench -p autograd`): the case list
//! of `bench_cases::autograd_cases`, the same one `panoster bench matmul elementwise softmax gather` runs.
//! Thread count: rayon's default (all cores, or `RAYON_NUM_THREADS`); it is printed in each group name.

use bench_cases::autograd_cases::autograd_cases;
use bench_cases::criterion_bench::{bench_cases, setup_from_env};
use criterion::{criterion_group, criterion_main, Criterion};

fn all_cases(c: &mut Criterion) {
    bench_cases(c, autograd_cases(), &setup_from_env());
}

criterion_group!(benches, all_cases);
criterion_main!(benches);

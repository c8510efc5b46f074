//! criterion benches of the autograd ops at point-cloud sizes (`cargo bench -p bench --bench autograd`): the
//! case list of `bench::autograd_cases`, the same one `panoster bench matmul elementwise softmax gather` runs.
//! Thread count: rayon's default (all cores, or `RAYON_NUM_THREADS`); it is printed in each group name.

mod criterion_cases;

use bench::autograd_cases::autograd_cases;
use criterion::{criterion_group, criterion_main, Criterion};
use criterion_cases::{bench_cases, setup_from_env};

fn all_cases(c: &mut Criterion) {
    bench_cases(c, autograd_cases(), &setup_from_env());
}

criterion_group!(benches, all_cases);
criterion_main!(benches);

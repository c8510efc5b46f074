//! criterion benches of the point-cloud and image ops (`cargo bench -p bench --bench ops`): the case list
//! of `bench::ops_cases` (grid subsampling, the pyramid, KPConv forward and forward+backward at
//! N = 80,000, H = 25, K = 15, C = 64 and 128, and PanosterS's 2-D ops at SalsaNext's sizes), the same one
//! `panoster bench geometry kpconv salsanext` runs.
//!
//! The scan is `$PANOSTER_SAMPLE_DATA` (default `../shared/data/semantickitti-sample` from the repo root),
//! or a simulated one. `PANOSTER_TORCH_INPUTS=cloud_N80000_H25.npz` (from `kpconv_torch_bench.py
//! --save-inputs DIR`) adds KPConv cases on exactly the PyTorch reference's neighbour lists.

mod criterion_cases;

use bench::ops_cases::ops_cases;
use criterion::{criterion_group, criterion_main, Criterion};
use criterion_cases::{bench_cases, setup_from_env};

fn all_cases(c: &mut Criterion) {
    bench_cases(c, ops_cases(), &setup_from_env());
}

criterion_group!(benches, all_cases);
criterion_main!(benches);

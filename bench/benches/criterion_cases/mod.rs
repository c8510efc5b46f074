//! Runs a case list under criterion (for the `cargo bench -p bench` targets): one criterion group per case,
//! named `NAME_Tthreads` with rayon's thread count, one id per prepared input.

use bench::{Case, Setup, Work};
use criterion::{Criterion, Throughput};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The setup of a criterion run: full size; the scan under `$PANOSTER_SAMPLE_DATA` (default
/// `../shared/data/semantickitti-sample` beside the repository) when it exists, else a simulated one;
/// the PyTorch reference's cloud from `$PANOSTER_TORCH_INPUTS`.
pub fn setup_from_env() -> Setup {
    let root = std::env::var_os("PANOSTER_SAMPLE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/semantickitti-sample"));
    Setup {
        size: bench::Size::Full,
        scan_root: root.exists().then_some(root),
        torch_inputs: std::env::var_os("PANOSTER_TORCH_INPUTS").map(PathBuf::from),
    }
}

/// Benchmarks every case of `cases` at `setup`; a case whose inputs cannot be built panics with why
/// (criterion has no error path).
pub fn bench_cases(c: &mut Criterion, cases: Vec<Case>, setup: &Setup) {
    let threads = rayon::current_num_threads();
    eprintln!(
        "scan: {}, {threads} threads",
        setup.scan_root.as_ref().map_or("simulated".into(), |p| p.display().to_string())
    );
    for case in cases {
        let prepared = (case.prepare)(setup).unwrap_or_else(|e| panic!("bench case {}: {e}", case.name));
        let mut g = c.benchmark_group(format!("{}_{threads}threads", case.name));
        let (samples, seconds) = case.criterion;
        g.sample_size(samples).measurement_time(Duration::from_secs(seconds));
        for mut p in prepared {
            match p.work {
                Work::Flops(f) => g.throughput(Throughput::Elements(f as u64)),
                Work::Bytes(b) => g.throughput(Throughput::Bytes(b as u64)),
                Work::Items(n, _) => g.throughput(Throughput::Elements(n as u64)),
            };
            g.bench_function(p.label.as_str(), |b| b.iter(|| (p.run)().unwrap()));
        }
        g.finish();
    }
}

//! The harness of `panoster bench`: the registry of [`Entry`]s (the shared per-op cases and the
//! whole-network and scoring entries of `crate::entries`), the timing (median of repeats after warm-up
//! runs, peak extra heap memory from [`crate::alloc_stats`]), and the report (a table on stdout, optional
//! JSON).

use crate::alloc_stats;
use crate::entries::{cases, eval, infer, memory, model, salsanext, train};
use crate::error::{BenchError, Result};
use serde_json::{json, Map, Value};
use std::path::PathBuf;
use std::time::Instant;

/// What a benchmark entry gets: the options and the thread count in force.
pub(crate) struct Ctx {
    /// Timed repetitions.
    pub(crate) repeat: usize,
    /// Warm-up runs.
    pub(crate) warmup: usize,
    /// Threads of the rayon pool the entry runs in.
    pub(crate) threads: usize,
    /// Dataset root for real-scan entries, if any.
    pub(crate) data: Option<PathBuf>,
}

/// One benchmark entry: a name, the group it belongs to, and what measures it.
pub struct Entry {
    /// Name matched by `panoster bench NAME` (also the `op` of its results unless it reports several).
    pub name: &'static str,
    /// Group matched by `panoster bench GROUP` (e.g. `matmul`, `kpconv`).
    pub group: &'static str,
    /// Runs the measurement(s).
    pub(crate) run: Run,
}

/// How an entry measures.
pub(crate) enum Run {
    /// A function of this binary (whole-network and scoring measurements).
    Measure(fn(&Ctx) -> Result<Vec<Measurement>>),
    /// A case of the list shared with the criterion benches ([`crate::all_cases`]).
    Cases(fn(&crate::Setup) -> Result<Vec<crate::Prepared>>),
}

impl Run {
    fn measure(&self, ctx: &Ctx) -> Result<Vec<Measurement>> {
        match self {
            Run::Measure(f) => f(ctx),
            Run::Cases(prepare) => cases::run_case(ctx, *prepare),
        }
    }
}

/// One measured result row.
#[derive(Clone, Debug)]
pub struct Measurement {
    /// Operation name (`op` in the JSON).
    pub(crate) op: String,
    /// Sizes and settings (`params` in the JSON).
    pub(crate) params: Map<String, Value>,
    /// Threads used.
    pub(crate) threads: usize,
    /// Median wall time of one run, seconds.
    pub(crate) median_s: f64,
    /// Floating-point operations of one run, where it applies.
    pub(crate) flops: Option<f64>,
    /// Bytes moved by one run, where a bandwidth figure applies.
    pub(crate) bytes: Option<f64>,
    /// Peak extra heap bytes during one run (above the live heap before it).
    pub(crate) peak_extra_bytes: Option<usize>,
    /// Items per run for a throughput figure (e.g. scans), with its unit.
    pub(crate) items: Option<(f64, &'static str)>,
}

impl Measurement {
    /// A measurement with only the required fields set.
    pub(crate) fn new(op: &str, params: Value, threads: usize, timing: Timing) -> Self {
        let params = match params {
            Value::Object(m) => m,
            _ => Map::new(),
        };
        Measurement {
            op: op.to_string(),
            params,
            threads,
            median_s: timing.median_s,
            flops: None,
            bytes: None,
            peak_extra_bytes: Some(timing.peak_extra_bytes),
            items: None,
        }
    }

    /// Sets the flop count of one run.
    pub(crate) fn flops(mut self, f: f64) -> Self {
        self.flops = Some(f);
        self
    }

    /// Sets the bytes moved by one run.
    pub(crate) fn bytes(mut self, b: f64) -> Self {
        self.bytes = Some(b);
        self
    }

    /// Sets the items processed by one run (for a rate such as scans/s).
    pub(crate) fn items(mut self, n: f64, unit: &'static str) -> Self {
        self.items = Some((n, unit));
        self
    }

    fn gflops(&self) -> Option<f64> {
        self.flops.map(|f| f / self.median_s / 1e9)
    }

    fn gbps(&self) -> Option<f64> {
        self.bytes.map(|b| b / self.median_s / 1e9)
    }

    fn to_json(&self) -> Value {
        let mut v = json!({
            "op": self.op,
            "params": Value::Object(self.params.clone()),
            "threads": self.threads,
            "median_s": self.median_s,
            "gflops": self.gflops(),
            "gbps": self.gbps(),
            "peak_extra_bytes": self.peak_extra_bytes,
        });
        if let Some((n, unit)) = self.items {
            v["rate"] = json!(n / self.median_s);
            v["rate_unit"] = json!(format!("{unit}/s"));
        }
        v
    }
}

/// Median time and peak extra heap memory of a measured closure.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Timing {
    /// Median seconds over the timed runs.
    pub(crate) median_s: f64,
    /// Largest peak extra heap bytes over the timed runs.
    pub(crate) peak_extra_bytes: usize,
}

/// Runs `f` `ctx.warmup` times untimed, then `ctx.repeat` times timed; returns the median and peak memory.
pub(crate) fn time_it<F: FnMut() -> R, R>(ctx: &Ctx, mut f: F) -> Timing {
    for _ in 0..ctx.warmup {
        std::hint::black_box(f());
    }
    let mut times = Vec::with_capacity(ctx.repeat.max(1));
    let mut peak = 0usize;
    for _ in 0..ctx.repeat.max(1) {
        let base = alloc_stats::reset_peak();
        let t = Instant::now();
        let r = f();
        let dt = t.elapsed().as_secs_f64();
        peak = peak.max(alloc_stats::peak_bytes().saturating_sub(base));
        drop(std::hint::black_box(r));
        times.push(dt);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    Timing { median_s: times[times.len() / 2], peak_extra_bytes: peak }
}

/// Every entry, in the order `panoster bench` runs them.
pub fn registry() -> Vec<Entry> {
    let mut all = cases::entries();
    all.extend(model::entries());
    all.extend(train::entries());
    all.extend(eval::entries());
    all.extend(infer::entries());
    all.extend(salsanext::entries());
    all.extend(memory::entries());
    all
}

fn fmt_bytes(b: usize) -> String {
    if b >= 1 << 30 {
        format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
    }
}

/// The line that names the GEMM kernel level of a run, the levels this CPU runs and how to force one.
pub fn kernel_level_line(level: autograd::linalg::KernelLevel) -> String {
    let runs: Vec<&str> = autograd::linalg::KernelLevel::supported().iter().map(|l| l.name()).collect();
    let how = if std::env::var_os(autograd::linalg::CPU_ENV).is_some() {
        "forced by"
    } else {
        "best of this CPU; force with"
    };
    format!("kernel level: {level} ({how} {}; this CPU runs {})", autograd::linalg::CPU_ENV, runs.join(", "))
}

/// What `panoster bench` was asked to run.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Entry or group names; every entry when empty.
    pub names: Vec<String>,
    /// Timed repetitions per measurement.
    pub repeat: usize,
    /// Untimed warm-up runs.
    pub warmup: usize,
    /// Dataset root whose first labelled scan the scan-based entries use (a simulated scan when `None`).
    pub data: Option<PathBuf>,
    /// Also write the results as a JSON array here.
    pub json: Option<PathBuf>,
    /// Where the GEMMs run (`cpu` or `cuda`), for the JSON rows.
    pub device: &'static str,
}

/// The entries `names` select (every entry when empty); an unknown name is an error listing the known ones.
pub fn select(names: &[String]) -> Result<Vec<Entry>> {
    let entries = registry();
    for want in names {
        if !entries.iter().any(|e| e.name == want || e.group == want) {
            let known: Vec<&str> = entries.iter().map(|e| e.name).collect();
            return Err(BenchError::Usage(format!("unknown bench entry '{want}'; known: {}", known.join(", "))));
        }
    }
    Ok(entries.into_iter().filter(|e| names.is_empty() || names.iter().any(|w| w == e.name || w == e.group)).collect())
}

/// Runs the entries `opts` selects in `pool`, printing a row per measurement, and writes the JSON.
pub fn run(opts: &BenchOptions, pool: &rayon::ThreadPool) -> Result<Vec<Measurement>> {
    let entries = select(&opts.names)?;
    let ctx =
        Ctx { repeat: opts.repeat, warmup: opts.warmup, threads: pool.current_num_threads(), data: opts.data.clone() };
    let mut results = Vec::new();
    let level = autograd::linalg::kernel_level();
    println!("{}", kernel_level_line(level));
    println!(
        "{:<22} {:<44} {:>3} {:>11} {:>9} {:>8} {:>11}",
        "op", "params", "thr", "median s", "GFLOP/s", "GB/s", "peak extra"
    );
    for e in &entries {
        let rows =
            pool.install(|| e.run.measure(&ctx)).map_err(|m| BenchError::within(format!("bench {}", e.name), m))?;
        for r in rows {
            let params = serde_json::to_string(&Value::Object(r.params.clone())).unwrap_or_default();
            let mut line = format!(
                "{:<22} {:<44} {:>3} {:>11.6} {:>9} {:>8} {:>11}",
                r.op,
                params,
                r.threads,
                r.median_s,
                r.gflops().map(|g| format!("{g:.1}")).unwrap_or_else(|| "-".into()),
                r.gbps().map(|g| format!("{g:.1}")).unwrap_or_else(|| "-".into()),
                r.peak_extra_bytes.map(fmt_bytes).unwrap_or_else(|| "-".into()),
            );
            if let Some((n, unit)) = r.items {
                line.push_str(&format!("  {:.1} {unit}/s", n / r.median_s));
            }
            println!("{line}");
            results.push(r);
        }
    }
    if let Some(path) = &opts.json {
        let rows = results
            .iter()
            .map(|r| {
                let mut v = r.to_json();
                v["device"] = json!(opts.device);
                v["kernel_level"] = json!(level.name());
                v
            })
            .collect();
        let text = serde_json::to_string_pretty(&Value::Array(rows))
            .map_err(|source| BenchError::Results { path: path.clone(), source })?;
        kitti::write_atomic(path, text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(results)
}

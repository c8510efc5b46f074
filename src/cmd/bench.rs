//! `panoster bench`: per-op and whole-network speed and memory (the `bench` crate's entries).

use crate::error::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `panoster bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Entries or groups to run (e.g. `matmul`, `kpconv`, `eval`); all when empty. `--list` shows them.
    pub ops: Vec<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also write the results as a JSON array to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Timed repetitions per measurement (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Untimed warm-up runs before the timed ones.
    #[arg(long, default_value_t = 1)]
    pub warmup: usize,
    /// Dataset root with real scans for the entries that use one (default: ../shared/data/semantickitti-sample
    /// when it exists, else a simulated scan).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// List the entries and exit.
    #[arg(long)]
    pub list: bool,
    /// Where the GEMMs run: cpu, cuda, or auto (cuda when this build has it and a GPU is present).
    #[arg(long, default_value = "auto")]
    pub device: String,
}

/// Runs `panoster bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    if args.list {
        println!("{}", bench::harness::kernel_level_line(autograd::linalg::kernel_level()));
        for e in bench::harness::registry() {
            println!("{:<24} (group {})", e.name, e.group);
        }
        return Ok(());
    }
    bench::harness::select(&args.ops)?;
    let device = super::select_device(&args.device)?;
    let pool = super::thread_pool(args.threads)?;
    let data = args.data.or_else(|| {
        let p = PathBuf::from("../shared/data/semantickitti-sample");
        p.exists().then_some(p)
    });
    let opts = bench::harness::BenchOptions {
        names: args.ops,
        repeat: args.repeat,
        warmup: args.warmup,
        data,
        json: args.json,
        device: if device == autograd::Device::Cuda { "cuda" } else { "cpu" },
    };
    bench::harness::run(&opts, &pool)?;
    Ok(())
}

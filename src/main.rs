//! `panoster`: train, infer, score and benchmark Panoster (panoptic LiDAR segmentation) from one binary.

mod cmd;
mod error;
mod render;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[global_allocator]
static ALLOC: bench::alloc_stats::CountingAlloc = bench::alloc_stats::CountingAlloc;

/// Panoster: end-to-end panoptic segmentation of LiDAR point clouds (Gasperini et al., RA-L 2021).
#[derive(Parser)]
#[command(name = "panoster", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train PanosterK or PanosterS (on the built-in synthetic data when no --data is given).
    Train(cmd::train::TrainArgs),
    /// Predict panoptic labels for whole scans and write them in the official layout.
    Infer(cmd::infer::InferArgs),
    /// Score predictions exactly as the SemanticKITTI panoptic benchmark does.
    Eval(cmd::eval::EvalArgs),
    /// Generate a synthetic SemanticKITTI-format dataset with the built-in LiDAR simulator.
    Synth(cmd::synth::SynthArgs),
    /// Render a scan (coloured by class or instance) as a bird's-eye PNG or a coloured PLY.
    View(cmd::view::ViewArgs),
    /// Measure per-op and whole-network speed and memory.
    Bench(cmd::bench::BenchArgs),
}

/// Reads the switches of the allocator and the profiler: `PANOSTER_BUFFER_POOL=0` stops the reuse of
/// large blocks (every one mapped fresh, as the system allocator does) and `PANOSTER_OP_PROFILE=1` turns
/// the per-op timer of the tape on, for side-by-side measurements (`docs/step-speed.md`).
fn read_switches() {
    if std::env::var_os("PANOSTER_BUFFER_POOL").is_some_and(|v| v == "0") {
        autograd::buffer_pool::set_caching(false);
    }
    if std::env::var_os("PANOSTER_OP_PROFILE").is_some_and(|v| v == "1") {
        autograd::op_profile::set_enabled(true);
    }
}

fn main() -> ExitCode {
    read_switches();
    let cli = Cli::parse();
    // A refused PANOSTER_CPU (a level this CPU lacks, or no level at all) stops here, before any work.
    if let Err(e) = autograd::linalg::init_kernel_level() {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Command::Train(a) => cmd::train::run(a),
        Command::Infer(a) => cmd::infer::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::View(a) => cmd::view::run(a),
        Command::Bench(a) => cmd::bench::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error::one_line(&e));
            ExitCode::FAILURE
        }
    }
}

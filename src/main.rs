//! `panoster`: train, infer, score and benchmark Panoster (panoptic LiDAR segmentation) from one binary.

mod alloc_stats;
mod bench;
mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[global_allocator]
static ALLOC: alloc_stats::CountingAlloc = alloc_stats::CountingAlloc;

/// Panoster: end-to-end panoptic segmentation of LiDAR point clouds (Gasperini et al., RA-L 2021).
#[derive(Parser)]
#[command(name = "panoster", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train PanosterK (on the built-in synthetic data when no --data is given).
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
    Bench(bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(a) => cmd::train::run(a),
        Command::Infer(a) => cmd::infer::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::View(a) => cmd::view::run(a),
        Command::Bench(a) => bench::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

//! `panoster synth`: make a synthetic SemanticKITTI dataset with the built-in LiDAR simulator.

use crate::error::{CliError, Result};
use clap::Args;
use kitti::CLASS_NAMES;
use sim::stats::comparison_table;
use sim::{generate_dataset, ScanStatistics, SequenceSpec, Summary, SynthConfig};
use std::path::PathBuf;

/// Arguments of `panoster synth`.
#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Dataset root to write (`DIR/sequences/SS/{velodyne,labels}/NNNNNN.*` and `DIR/synth.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// Scans per sequence, for sequences listed without their own count.
    #[arg(long, default_value_t = 40)]
    pub scans: usize,
    /// Master seed: the same seed gives the same bytes, whatever the number of threads.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sequences to make, comma-separated, each `SS` or `SS:N` (N scans); the default is the built-in dataset's
    /// 40 training scans in 00 and 40 validation scans in 08.
    #[arg(long, default_value = "00,08:40")]
    pub sequences: String,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the fraction of points per training class and the instances per thing class.
    #[arg(long)]
    pub stats: bool,
    /// With --stats: a real SemanticKITTI dataset root whose scans' statistics (range histogram, points per
    /// ring, points per car against distance, class shares, points per scan) are printed beside the
    /// synthetic ones.
    #[arg(long, requires = "stats")]
    pub compare: Option<PathBuf>,
    /// Sequences of --compare to read (`SS,SS` or a split name).
    #[arg(long, default_value = "00")]
    pub compare_split: String,
    /// No progress (neither the bar nor the lines).
    #[arg(long)]
    pub quiet: bool,
}

/// Parses `00,08:8` into sequence specs, `default` scans where no count is given.
fn parse_sequences(s: &str, default: usize) -> Result<Vec<SequenceSpec>> {
    s.split(',')
        .map(|item| {
            let item = item.trim();
            let (seq, n) = match item.split_once(':') {
                Some((a, b)) => (a, b.trim().parse::<usize>().ok()),
                None => (item, Some(default)),
            };
            match (seq.trim().parse::<u32>(), n) {
                (Ok(sequence), Some(scans)) if sequence <= 99 => Ok(SequenceSpec { sequence, scans }),
                _ => Err(CliError::Usage(format!(
                    "bad --sequences entry '{item}': expected SS or SS:N, e.g. 00,08:8 (sequences 0-99)"
                ))),
            }
        })
        .collect()
}

/// The per-class table printed by `--stats`.
fn stats_table(s: &Summary) -> String {
    let total = s.points.max(1) as f64;
    let mut out = format!("{:<14} {:>10} {:>8} {:>10}\n", "class", "points", "share", "instances");
    for (t, name) in CLASS_NAMES.iter().enumerate() {
        let inst = if (1..=8).contains(&t) { s.class_instances[t].to_string() } else { String::new() };
        let pct = 100.0 * s.class_points[t] as f64 / total;
        out.push_str(&format!("{name:<14} {:>10} {pct:>7.2}% {inst:>10}\n", s.class_points[t]));
    }
    out
}

/// Runs `panoster synth`.
pub fn run(args: SynthArgs) -> Result<()> {
    let cfg = SynthConfig {
        seed: args.seed,
        sequences: parse_sequences(&args.sequences, args.scans)?,
        ..SynthConfig::default()
    };
    crate::cmd::thread_pool(args.threads)?.install(|| synth(&args, &cfg))
}

/// `panoster synth` inside its pool: the dataset, then the statistics when asked.
fn synth(args: &SynthArgs, cfg: &SynthConfig) -> Result<()> {
    let threads = rayon::current_num_threads();
    let summary = generate_dataset(cfg, &args.out, !args.quiet)?;
    println!(
        "wrote {} scans ({} points, {:.0} per scan) to {} in {:.2} s: {:.1} scans/s on {} threads",
        summary.scans,
        summary.points,
        summary.points as f64 / summary.scans.max(1) as f64,
        args.out.display(),
        summary.seconds,
        summary.scans_per_second(),
        threads
    );
    if args.stats {
        print!("{}", stats_table(&summary));
        let synthetic = ScanStatistics::of_simulation(cfg);
        let mut sets = vec![("synthetic", &synthetic)];
        let real = match &args.compare {
            Some(dir) => {
                let seqs = kitti::parse_split(&args.compare_split)?;
                Some(ScanStatistics::of_dataset(dir, &seqs)?)
            }
            None => None,
        };
        if let Some(r) = &real {
            sets.push(("real", r));
        }
        println!();
        print!("{}", comparison_table(&sets));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequences_parse_with_and_without_counts() {
        let s = parse_sequences("00, 08:8", 40).unwrap();
        assert_eq!(s, vec![SequenceSpec { sequence: 0, scans: 40 }, SequenceSpec { sequence: 8, scans: 8 }]);
        assert!(parse_sequences("x", 1).is_err());
        assert!(parse_sequences("08:", 1).is_err());
        assert!(parse_sequences("100", 1).is_err());
    }
}

//! `panoster eval`: score predictions exactly as the SemanticKITTI panoptic benchmark (`evaluate_panoptic.py`).

use crate::error::{CliError, Result};
use clap::Args;
use eval::panoptic::{evaluate_pairs, pair_files, DEFAULT_MIN_POINTS};
use kitti::{parse_split, unknown_ids_warning, write_atomic};
use progress::Progress;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `panoster eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Dataset root holding `sequences/SS/labels/NNNNNN.label` (and `velodyne/`, used to check counts).
    #[arg(long, short = 'd')]
    pub dataset: PathBuf,
    /// Prediction root holding `sequences/SS/predictions/NNNNNN.label` (default: the dataset itself).
    #[arg(long, short = 'p')]
    pub predictions: Option<PathBuf>,
    /// `valid` (08), `train`, `test` or a comma-separated list of sequences such as `08,09`.
    #[arg(long, short = 's', default_value = "valid")]
    pub split: String,
    /// Unmatched segments smaller than this are neither FN nor FP (the benchmark uses 50).
    #[arg(long, default_value_t = DEFAULT_MIN_POINTS)]
    pub min_points: u32,
    /// Also write the scores (fractions in [0, 1]) as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `; skipped N predictions of unlabeled scans (first: PATH)`, or nothing when there are none.
fn unlabeled_note(unlabeled: &[PathBuf]) -> String {
    match unlabeled.first() {
        None => String::new(),
        Some(first) => {
            format!("; skipped {} prediction(s) of scans without labels (first: {})", unlabeled.len(), first.display())
        }
    }
}

/// Runs `panoster eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let sequences = parse_split(&args.split)?;
    let pool = super::thread_pool(args.threads)?;
    let pairing = pair_files(&args.dataset, args.predictions.as_deref(), &sequences)?;
    let pairs = pairing.pairs;
    if pairs.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no label files in split '{}'{}",
            args.dataset.display(),
            args.split,
            unlabeled_note(&pairing.unlabeled)
        )));
    }
    if !pairing.unlabeled.is_empty() {
        eprintln!("scoring {} labeled scans{}", pairs.len(), unlabeled_note(&pairing.unlabeled));
    }
    let (progress, start) = (Progress::new("scoring", "scans", pairs.len() as u64, true), Instant::now());
    let result = pool.install(|| evaluate_pairs(&pairs, args.min_points, &|| progress.inc()));
    progress.finish();
    let eval = result?;
    let secs = start.elapsed().as_secs_f64();
    let scores = eval.summary();
    println!(
        "panoptic evaluation of split '{}' (min points {}), {:.2} s ({:.0} scans/s)",
        args.split,
        args.min_points,
        secs,
        pairs.len() as f64 / secs.max(1e-9)
    );
    print!("{}", scores.report());
    let warnings = [(eval.unknown_gt_points(), "the ground truth"), (eval.unknown_pred_points(), "the predictions")];
    for (n, what) in warnings {
        if let Some(w) = unknown_ids_warning(n as usize, what) {
            eprintln!("{w}");
        }
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&scores.to_json())
            .map_err(|e| CliError::json(format!("{}: cannot write", path.display()), e))?;
        write_atomic(path, text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

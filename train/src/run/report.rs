//! Everything a training run prints: the set-up lines, the loop's progress (a bar on a terminal, else lines
//! on the schedule of every long job, `progress::Schedule`), the validation scores, the new best
//! checkpoint, how the run ended. Only rank 0 speaks; the other ranks' reporter is silent.

use crate::config::{presets, TrainConfig};
use crate::data::{DatasetStats, Skipped};
use crate::memory::{size, MemoryEstimate};
use crate::metrics::StepRecord;
use crate::validate::{car_rq, thing_counts, Validation};
use kitti::ScanRef;
use progress::Progress;
use sim::Summary;
use std::path::Path;

/// `--dry-run`'s report: the preset, the network's `lines`, the data, then the config in force (the
/// preset's file with what `--config`, `--steps`, `--seed` or `--batch-scans` changed marked).
pub(crate) fn print_dry_run(cfg: &TrainConfig, lines: &[String], data: Option<&Path>) -> crate::Result<()> {
    println!("# panoster train --dry-run: preset '{}' ({})", cfg.preset, presets::path(&cfg.preset).display());
    for l in lines {
        println!("# {l}");
    }
    match data {
        Some(d) => println!("# data: {}", d.display()),
        None => println!("# data: the built-in synthetic dataset (made on first use)"),
    }
    println!();
    print!("{}", presets::annotated(cfg)?);
    Ok(())
}

/// The console of a run.
pub(crate) struct Reporter {
    /// Rank 0: the only one that prints.
    lead: bool,
    /// Progress wanted (`--quiet` turns it off).
    progress: bool,
    /// The loop's progress over the steps, once the loop runs.
    bar: Option<Progress>,
}

/// The two lines of a validation: the network's own predictions, then with post-processing.
fn scores_line(step: u64, v: &Validation) -> String {
    let (s, p) = (&v.scores, &v.post);
    let ([tp, fp, fn_], [ptp, pfp, pfn]) = (thing_counts(s), thing_counts(p));
    format!(
        "step {step}: validation PQ {:.3}  PQ-dagger {:.3}  RQ_th {:.3}  SQ {:.3}  mIoU {:.3}  car RQ {:.3}  \
         things TP/FP/FN {tp}/{fp}/{fn_}  clusters/scan {:.1} (objects {:.1})  ({} scans, {:.1} s)\n  \
         with post: PQ {:.3}  RQ_th {:.3}  car RQ {:.3}  things TP/FP/FN {ptp}/{pfp}/{pfn}",
        s.pq,
        s.pq_dagger,
        s.rq_th,
        s.sq,
        s.miou,
        car_rq(s),
        v.clusters_per_scan,
        v.objects_per_scan,
        s.scans,
        v.seconds,
        p.pq,
        p.rq_th,
        car_rq(p)
    )
}

impl Reporter {
    /// The reporter of rank `rank`; `progress` as asked (`--quiet` off).
    pub(crate) fn new(rank: usize, progress: bool) -> Reporter {
        Reporter { lead: rank == 0, progress, bar: None }
    }

    /// A line (above the bar while it is drawn).
    pub(crate) fn say(&self, m: impl AsRef<str>) {
        if !self.lead {
            return;
        }
        match &self.bar {
            Some(b) => b.println(m),
            None => println!("{}", m.as_ref()),
        }
    }

    /// Where the synthetic dataset is.
    pub(crate) fn synthetic_data(&self, dir: &Path) {
        self.say(format!("data: the built-in synthetic dataset in {} (made once, then reused)", dir.display()));
    }

    /// How long making the synthetic dataset took (nothing when it was already there).
    pub(crate) fn synthetic_made(&self, s: &Summary) {
        if s.seconds > 0.0 {
            self.say(format!("  made {} scans in {:.1} s ({:.1} scans/s)", s.scans, s.seconds, s.scans_per_second()));
        }
    }

    /// The run folder, the splits and the ranks.
    pub(crate) fn setup(
        &self,
        dir: &Path,
        cfg: &TrainConfig,
        scans: (&[ScanRef], &[ScanRef]),
        skipped: (&Skipped, &Skipped),
    ) {
        let (train, valid) = scans;
        let validation = if valid.is_empty() {
            format!(
                "validation off: split '{}' holds no labelled scan (data.valid_optional); the trained network \
                 will be last.safetensors",
                cfg.data.valid_split
            )
        } else {
            format!("validating on {} (split '{}')", valid.len(), cfg.data.valid_split)
        };
        self.say(format!(
            "run folder: {}\ntraining on {} scans (split '{}'), {validation}",
            dir.display(),
            train.len(),
            cfg.data.train_split,
        ));
        let (s, v) = skipped;
        if s.unlabeled + v.unlabeled > 0 {
            self.say(format!(
                "  note: scans without a label file are skipped ({} in training, {} in validation)",
                s.unlabeled, v.unlabeled
            ));
        }
        for (split, empty) in [("training", &s.empty), ("validation", &v.empty)] {
            if let Some(first) = empty.first() {
                self.say(format!(
                    "  note: {} {split} scan(s) without points (0-byte scans) are skipped: {}{}",
                    empty.len(),
                    first.display(),
                    if empty.len() > 1 { " and more" } else { "" }
                ));
            }
        }
    }

    /// The simulator scans mixed into the training samples and the batch-norm recalibration.
    pub(crate) fn rehearsal(&self, (share, calibration): (f64, f64), scans: usize, dir: &Path) {
        self.say(format!(
            "rehearsal: {:.0}% of the training samples and {:.0}% of the batch-norm recalibration from the \
             {scans} simulator scans in {}",
            100.0 * share,
            100.0 * calibration,
            dir.display()
        ));
    }

    /// The data-parallel layout.
    pub(crate) fn ranks(&self, ranks: usize, batch_scans: usize) {
        if ranks > 1 {
            self.say(format!(
                "data parallel: {ranks} ranks, {batch_scans} scans per step ({} per rank), gradients summed in rank order",
                batch_scans / ranks
            ));
        }
    }

    /// Freshly computed dataset statistics; `per_scan` says what `mean_points` counts.
    /// PanosterS has no pyramid, so no neighbour limits to print.
    pub(crate) fn dataset_stats(&self, st: &DatasetStats, per_scan: &str) {
        let limits = match st.neighbor_limits.as_slice() {
            [] => String::new(),
            l => format!("neighbour limits {l:?}, "),
        };
        self.say(format!("dataset statistics: {limits}{:.0} {per_scan}", st.mean_points));
    }

    /// The memory estimate of a step at the dataset's statistics, and the memory `available`.
    pub(crate) fn memory(&self, est: &MemoryEstimate, available: &str) {
        let (n, unit) = est.points;
        self.say(format!(
            "memory: about {} per step (parameters, gradients and optimiser state {}, the tape of one scan at \
             {n:.0} {unit} {}, {} samples {}); available {available}",
            size(est.total()),
            size(est.state_bytes()),
            size(est.tape),
            est.prefetch + 1,
            size(est.samples)
        ));
    }

    /// Labelled points whose raw id the SemanticKITTI table does not know.
    pub(crate) fn unknown_ids(&self, st: &DatasetStats) {
        if st.unknown_ids > 0 {
            self.say(format!(
                "  warning: {} labelled points have raw ids outside the SemanticKITTI table (ignored)",
                st.unknown_ids
            ));
        }
    }

    /// Starts the loop's progress at step `first` of `total`.
    pub(crate) fn start_loop(&mut self, first: u64, total: u64) {
        let bar = Progress::new("training", "steps", total, self.lead && self.progress).starting_at(first);
        self.bar = Some(bar);
    }

    /// A finished step: its losses and speed after the count.
    pub(crate) fn step(&self, rec: &StepRecord) {
        let Some(b) = &self.bar else { return };
        let pts = rec.points as f64 / rec.seconds.max(1e-9);
        b.set_message(format!("{} {:.1}k pts/s", rec.loss_summary(), pts / 1000.0));
        b.set_position(rec.step);
    }

    /// A validation's scores.
    pub(crate) fn validation(&self, step: u64, v: &Validation) {
        self.say(scores_line(step, v));
    }

    /// The end of a run without validation: where its network is.
    pub(crate) fn unvalidated(&self, last: &Path) {
        self.say(format!("no validation scans, so no best checkpoint: the trained network is {}", last.display()));
    }

    /// A new best checkpoint.
    pub(crate) fn new_best(&self, pq: f64, path: &Path) {
        self.say(format!("  new best PQ {pq:.3}: {}", path.display()));
    }

    /// The bar stops where it is (the run stops early).
    pub(crate) fn abandon(&self) {
        if let Some(b) = &self.bar {
            b.abandon();
        }
    }

    /// The loop is over: the bar goes.
    pub(crate) fn finish_loop(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish();
        }
    }

    /// Ctrl-C: where the checkpoint is and how to continue.
    pub(crate) fn interrupted(&self, step: u64, last: &Path, dir: &Path) {
        self.abandon();
        self.say(format!(
            "interrupted: checkpoint written at step {step} to {}; continue with --resume --out {}",
            last.display(),
            dir.display()
        ));
    }
}

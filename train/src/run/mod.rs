//! A whole training run (`panoster train`), in three parts: the run folder (`folder`: where it is,
//! what it holds, new or resumed), the training loop (`train_loop`: steps, validation,
//! checkpoints, Ctrl-C and non-finite steps) and the console (`report`: everything the run prints, from
//! rank 0 only).
//! This file resolves the config, sets up the data (`data`) and the state, and hands them to the loop.
//!
//! Run folder: `config.toml` (the resolved config), `run.json` (data root), `dataset_stats.json`,
//! `metrics.jsonl`, `curves.svg`, `last.safetensors`, `best.safetensors` (best validation PQ),
//! `scores.json` (the final validation in the `panoster eval --json` format) and, while a run trains there,
//! `run.lock` (`lock`). Before anything large is allocated the memory estimate ([`crate::memory`]) is
//! checked against the machine's.

pub(crate) mod data;
pub(crate) mod folder;
pub(crate) mod lock;
pub(crate) mod report;
pub(crate) mod train_loop;

use crate::config::TrainConfig;
use crate::data::{labeled_scans, labeled_scans_if_any, Skipped};
use crate::distributed::{shard, GradSync, SingleProcess};
use crate::error::{Result, TrainError};
use crate::interrupt;
use crate::memory;
use crate::metrics::MetricsLog;
use crate::network::{with_network, NetworkJob, TrainNetwork};
use crate::state::{init_weights_from, TrainState};
use data::{data_root, rehearsal_scans, shared_stats};
use eval::panoptic::Scores;
use folder::{RunFolder, RunInfo, CONFIG_FILE, NEEDS_OUT};
use kitti::ScanRef;
use lock::RunLock;
use report::Reporter;
use std::path::{Path, PathBuf};
use std::time::Instant;
use train_loop::{train_loop, LoopContext, LoopEnd};

/// What `panoster train` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// Dataset root (SemanticKITTI layout); `None` uses the built-in synthetic dataset.
    pub data: Option<PathBuf>,
    /// Preset name (`tiny` by default).
    pub preset: Option<String>,
    /// TOML file merged over the preset.
    pub config: Option<PathBuf>,
    /// Run folder; `None` makes `runs/<preset>-<UTC date-time>`.
    pub out: Option<PathBuf>,
    /// Overrides `run.steps`.
    pub steps: Option<u64>,
    /// Overrides `run.seed`.
    pub seed: Option<u64>,
    /// Continue the run in `out` from its `last.safetensors`.
    pub resume: bool,
    /// Print the parameter count and the config, then stop.
    pub dry_run: bool,
    /// Network weights to start from (another run's checkpoint; optimiser and step start fresh).
    pub init_from: Option<PathBuf>,
    /// Where the synthetic dataset is made (default `.panoster-cache`).
    pub cache_dir: Option<PathBuf>,
    /// Show the progress of the long jobs (a bar on a terminal, else lines).
    pub progress: bool,
    /// Overrides `optim.batch_scans` (scans per step, split between the ranks of a distributed run).
    pub batch_scans: Option<usize>,
    /// Overrides `data.valid_split` (the split validated on), which must then hold labelled scans.
    pub valid_split: Option<String>,
    /// Train even when the memory estimate exceeds the memory available (a warning instead of the refusal).
    pub skip_memory_check: bool,
}

/// How a run ended.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Steps completed.
    pub step: u64,
    /// True when stopped by Ctrl-C (a checkpoint was written).
    pub interrupted: bool,
    /// The final validation (absent after an interrupt or a dry run).
    pub scores: Option<Scores>,
    /// Wall-clock seconds of this invocation.
    pub seconds: f64,
}

impl Outcome {
    /// The outcome of a run that trained nothing (a dry run, a rank other than 0's dry run).
    fn nothing() -> Outcome {
        Outcome { run_dir: PathBuf::new(), step: 0, interrupted: false, scores: None, seconds: 0.0 }
    }
}

/// The config of a new run (preset, file, command-line overrides) or of the run being resumed.
fn resolve_config(opts: &TrainOptions, run_dir: Option<&Path>) -> Result<TrainConfig> {
    let mut cfg = if opts.resume {
        if opts.preset.is_some() || opts.config.is_some() || opts.seed.is_some() || opts.valid_split.is_some() {
            return Err(TrainError::Usage(
                "--resume continues a run with the config saved in its folder: drop --preset, --config, --seed and \
                 --valid-split (only --steps may change)"
                    .into(),
            ));
        }
        let path = run_dir.ok_or_else(|| TrainError::Usage(NEEDS_OUT.into()))?.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| TrainError::io(&path, "cannot read the run's config (nothing to resume)", e))?;
        TrainConfig::from_toml(&text, &path)?
    } else {
        let text = match &opts.config {
            Some(p) => Some(std::fs::read_to_string(p).map_err(|e| TrainError::io(p, "cannot read", e))?),
            None => None,
        };
        let over = text.as_deref().zip(opts.config.as_deref());
        TrainConfig::resolve(opts.preset.as_deref(), over)?
    };
    if let Some(s) = opts.steps {
        cfg.run.steps = s;
    }
    if let Some(s) = opts.seed {
        cfg.run.seed = s;
    }
    if let Some(s) = &opts.valid_split {
        // A split the user names must hold labelled scans.
        (cfg.data.valid_split, cfg.data.valid_optional) = (s.clone(), false);
    }
    if let Some(b) = opts.batch_scans {
        if opts.resume && b != cfg.optim.batch_scans {
            return Err(TrainError::Usage(format!(
                "--resume continues with the run's optim.batch_scans = {}: drop --batch-scans {b}",
                cfg.optim.batch_scans
            )));
        }
        cfg.optim.batch_scans = b;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// `--dry-run`: the memory estimate, the network's sizes and the resolved config, nothing trained. The
/// network is built (for its sizes) only when the estimate fits the memory available.
fn dry_run<M: TrainNetwork>(cfg: &TrainConfig, opts: &TrainOptions) -> Result<Outcome> {
    let est = memory::estimate::<M>(cfg, None)?;
    let mut lines = est.lines();
    lines.push(format!("  ({}); memory available: {}", M::ESTIMATE_BASIS, available_line(&memory::available())));
    match check_bounds::<M>(cfg, opts) {
        Ok(_) => lines.extend(M::from_config(cfg)?.describe(cfg)),
        Err(e) => lines.push(format!("this run would be refused: {e}")),
    }
    report::print_dry_run(cfg, &lines, opts.data.as_deref())?;
    Ok(Outcome::nothing())
}

/// The memory available, for a line of the report.
fn available_line(a: &Option<memory::Available>) -> String {
    a.as_ref().map_or("unknown (not checked)".into(), |a| format!("{} ({})", memory::size(a.bytes), a.source))
}

/// Refuses `needed` bytes (what `what` needs) over the memory available, unless `--skip-memory-check`
/// (then the warning to print).
fn memory_check(needed: f64, what: &str, opts: &TrainOptions) -> Result<Option<String>> {
    memory::check(needed, what, memory::available().as_ref(), opts.skip_memory_check)
}

/// The checks before anything large is allocated (the parameters, the dataset statistics): the model's
/// state, then a step at the most a scan can have (PanosterK: `data.max_points`; PanosterS: the image).
fn check_bounds<M: TrainNetwork>(cfg: &TrainConfig, opts: &TrainOptions) -> Result<Vec<String>> {
    let est = memory::estimate::<M>(cfg, None)?;
    let model = format!(
        "this model ({} parameters, {} for the weights alone; with their gradients and optimiser state)",
        est.parameter_count,
        memory::size(est.parameters)
    );
    let (n, unit) = est.points;
    let step = format!("a training step at {n:.0} {unit} per scan (the most a scan has)");
    let warnings = [memory_check(est.state_bytes(), &model, opts)?, memory_check(est.total(), &step, opts)?];
    Ok(warnings.into_iter().flatten().collect())
}

/// Runs `panoster train` with `opts` in one process.
pub fn run(opts: TrainOptions) -> Result<Outcome> {
    run_with(opts, &SingleProcess)
}

/// Runs `panoster train` with `opts` as one rank of a data-parallel job: every rank trains on its block of
/// each step's scans and `sync` sums the gradients; rank 0 alone writes the run folder (config, logs,
/// checkpoints) and validates. The run folder and the data are read by every rank (a shared file system).
pub fn run_with(mut opts: TrainOptions, sync: &dyn GradSync) -> Result<Outcome> {
    let rank = sync.rank();
    if rank != 0 {
        opts.progress = false;
    }
    let result = run_rank(opts, sync);
    match result {
        Err(e) if rank != 0 => Err(e.within(format!("rank {rank}: stopped"))),
        r => r,
    }
}

fn run_rank(opts: TrainOptions, sync: &dyn GradSync) -> Result<Outcome> {
    let start = Instant::now();
    let rank = sync.rank();
    if opts.resume && opts.out.is_none() {
        return Err(TrainError::Usage(NEEDS_OUT.into()));
    }
    let cfg = resolve_config(&opts, opts.out.as_deref())?;
    let _ = shard(cfg.optim.batch_scans, sync.ranks(), rank)?;
    with_network(cfg.model.arch(), Rank { opts: &opts, sync, cfg: &cfg, start })
}

/// A rank's run once its config is known, for the network the config names.
struct Rank<'a> {
    opts: &'a TrainOptions,
    sync: &'a dyn GradSync,
    cfg: &'a TrainConfig,
    start: Instant,
}

impl NetworkJob for Rank<'_> {
    type Output = Result<Outcome>;
    fn run<M: TrainNetwork>(self) -> Result<Outcome> {
        train_rank::<M>(self.opts, self.sync, self.cfg, self.start)
    }
}

/// The run folder and the data of a run, once resolved.
struct RunData {
    folder: RunFolder,
    /// Rank 0's lock of the folder, held until the run returns.
    _lock: Option<RunLock>,
    info: RunInfo,
    train_scans: Vec<ScanRef>,
    /// Empty when validation is off (`data.valid_optional` and no labelled validation scan).
    valid_scans: Vec<ScanRef>,
    /// The simulator scans of rehearsal (empty without).
    rehearsal_scans: Vec<ScanRef>,
}

/// The run folder (chosen, created, checked), the data root (made if synthetic) and its scans.
fn open_run(opts: &TrainOptions, sync: &dyn GradSync, cfg: &TrainConfig, report: &Reporter) -> Result<RunData> {
    let lead = sync.rank() == 0;
    let chosen = RunFolder::choose(opts.out.as_deref(), &cfg.preset, opts.resume)?;
    // A default run folder has the start time in its name: every rank takes rank 0's.
    let shared = sync.share_from_rank0(chosen.dir().to_string_lossy().as_bytes())?;
    let folder = RunFolder::at(PathBuf::from(
        String::from_utf8(shared)
            .map_err(|source| TrainError::Utf8 { what: "the run folder's name from rank 0", source })?,
    ));
    // A folder this call makes is removed again if the setup below refuses the run while it is empty.
    let created = lead && !folder.dir().exists();
    let lock = if lead {
        folder.create()?;
        let lock = RunLock::acquire(folder.dir(), |m| report.say(m))?;
        folder.check_new(opts.resume)?;
        folder.remove_temporaries()?;
        Some(lock)
    } else {
        None
    };
    match open_data(opts, sync, cfg, report, &folder) {
        Ok((info, (train_scans, valid_scans, rehearsal_scans))) => {
            Ok(RunData { folder, _lock: lock, info, train_scans, valid_scans, rehearsal_scans })
        }
        Err(e) => {
            // The lock file goes with the lock; a run that never started leaves no empty folder behind.
            drop(lock);
            if created {
                folder.remove_if_empty();
            }
            Err(e)
        }
    }
}

/// A run's training, validation (empty when validation is off) and rehearsal scans.
type RunScans = (Vec<ScanRef>, Vec<ScanRef>, Vec<ScanRef>);

/// The data root (made if synthetic) and its training, validation and rehearsal scans, checked against the
/// config; rank 0 writes the run's setup into `folder`.
fn open_data(
    opts: &TrainOptions,
    sync: &dyn GradSync,
    cfg: &TrainConfig,
    report: &Reporter,
    folder: &RunFolder,
) -> Result<(RunInfo, RunScans)> {
    let lead = sync.rank() == 0;
    let saved = folder.saved_run_info()?;
    if opts.resume && opts.data.is_none() && saved.is_none() {
        // Without it the run would silently continue on the synthetic dataset.
        return Err(TrainError::file(
            folder.dir().join(folder::RUN_FILE),
            "missing, so the data this run trained on is unknown: pass --data to resume it",
        ));
    }
    // The user's own scans are listed before anything is made, so that a wrong --data is refused before
    // rehearsal's simulator scans are generated; every rank lists them alike, so none waits on another.
    let own = opts.data.as_deref().map(|d| split_scans(d, cfg)).transpose()?;
    // Rank 0 makes the synthetic dataset (if needed) before the others look for it.
    if !lead {
        sync.barrier()?;
    }
    let info = data_root(cfg, opts, saved, report)?;
    let rehearsal_scans = rehearsal_scans(cfg, opts, report)?;
    if lead {
        sync.barrier()?;
    }
    let ((train_scans, skipped), (valid_scans, vskipped)) = match own {
        Some(scans) => scans,
        None => split_scans(&info.data, cfg)?,
    };
    check_batch(cfg, (train_scans.len(), rehearsal_scans.len()), &info.data)?;
    if lead {
        folder.write_setup(cfg, &info)?;
    }
    report.setup(folder.dir(), cfg, (&train_scans, &valid_scans), (&skipped, &vskipped));
    report.ranks(sync.ranks(), cfg.optim.batch_scans);
    Ok((info, (train_scans, valid_scans, rehearsal_scans)))
}

/// The labelled scans of one split, with what it skipped.
type SplitScans = (Vec<ScanRef>, Skipped);

/// The labelled scans of the training and validation splits under `root`.
fn split_scans(root: &Path, cfg: &TrainConfig) -> Result<(SplitScans, SplitScans)> {
    let train = labeled_scans(root, &cfg.data.train_split)?;
    let valid = if cfg.data.valid_optional {
        labeled_scans_if_any(root, &cfg.data.valid_split)?
    } else {
        labeled_scans(root, &cfg.data.valid_split)?
    };
    Ok((train, valid))
}

/// Refuses a batch of more scans than a step draws from (the training split's, and the simulator's when
/// rehearsal mixes them in): each step would train on every scan many times over, a step of
/// `optim.batch_scans = 100000` on 40 scans taking hours before its first line.
fn check_batch(cfg: &TrainConfig, (own, rehearsal): (usize, usize), root: &Path) -> Result<()> {
    let batch = cfg.optim.batch_scans;
    let scans = own + rehearsal;
    if batch <= scans {
        return Ok(());
    }
    let of = if rehearsal == 0 {
        format!("the {own} scans of the training split '{}' in {}", cfg.data.train_split, root.display())
    } else {
        format!(
            "the {scans} scans a step draws from ({own} of the training split '{}' in {} and {rehearsal} \
             rehearsal scans)",
            cfg.data.train_split,
            root.display()
        )
    };
    Err(TrainError::config(
        "optim.batch_scans",
        format!(
            "= {batch} is more than {of}: a step trains on optim.batch_scans scans, so at most {scans} \
             (--batch-scans overrides it)"
        ),
    ))
}

/// The run of one rank with the network `M`: the dry run, or the run folder, the data, the state (new,
/// from `--init-from` or resumed), the loop and the curves.
fn train_rank<M: TrainNetwork>(
    opts: &TrainOptions,
    sync: &dyn GradSync,
    cfg: &TrainConfig,
    start: Instant,
) -> Result<Outcome> {
    let (rank, lead) = (sync.rank(), sync.rank() == 0);
    if opts.dry_run {
        if !lead {
            return Ok(Outcome::nothing());
        }
        return dry_run::<M>(cfg, opts);
    }
    let mut report = Reporter::new(rank, opts.progress);
    for w in check_bounds::<M>(cfg, opts)? {
        report.say(w);
    }
    let RunData { folder, _lock, info, train_scans, valid_scans, rehearsal_scans } =
        open_run(opts, sync, cfg, &report)?;
    let (mut state, stats) = if opts.resume {
        let last = folder.last();
        let (s, st) = TrainState::<M>::load(&last, cfg)?;
        report.say(format!("resuming from {} at step {}", last.display(), s.step));
        (s, st)
    } else {
        let st = shared_stats::<M>(opts, sync, &folder, &info, &train_scans, cfg, &report)?;
        report.unknown_ids(&st);
        let est = memory::estimate::<M>(cfg, Some(&st))?;
        report.memory(&est, &available_line(&memory::available()));
        if let Some(w) = memory_check(est.total(), "a training step of this run", opts)? {
            report.say(w);
        }
        let mut state = TrainState::<M>::new(cfg)?;
        if let Some(p) = &opts.init_from {
            init_weights_from(p, &mut state.model)?;
            report.say(format!("network weights from {}", p.display()));
        }
        (state, st)
    };
    report.say(format!(
        "{} preset '{}': {} parameters; {} steps of {} scan(s), lr {} per step (optimizer {:?})",
        M::NAME,
        cfg.preset,
        state.model.num_parameters(),
        cfg.run.steps,
        cfg.optim.batch_scans,
        cfg.optim.lr,
        cfg.optim.optimizer
    ));
    let mut log = if lead { Some(MetricsLog::open(folder.dir(), opts.resume.then_some(state.step))?) } else { None };
    interrupt::install()?;
    interrupt::clear();
    let ctx = LoopContext {
        cfg,
        stats: &stats,
        folder: &folder,
        train_scans: &train_scans,
        valid_scans: &valid_scans,
        rehearsal_scans: &rehearsal_scans,
        opts,
        sync,
    };
    let ended = train_loop(&mut state, &ctx, log.as_mut(), &mut report);
    if lead {
        folder.write_curves();
    }
    let (interrupted, scores) = match ended? {
        LoopEnd::Interrupted => (true, None),
        LoopEnd::Finished(s) => (false, s),
    };
    let run_dir = folder.dir().to_path_buf();
    Ok(Outcome { run_dir, step: state.step, interrupted, scores, seconds: start.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::folder::RUN_FILE;
    use super::*;
    use crate::state::LAST;

    /// A run folder under the temporary directory, empty.
    fn run_folder(name: &str) -> kitti::TempDir {
        kitti::TempDir::new(&format!("run-{name}")).unwrap()
    }

    #[test]
    fn a_corrupt_run_file_is_an_error_naming_it() {
        let dir = run_folder("corrupt");
        std::fs::write(dir.join(RUN_FILE), "{\"data\": ").unwrap();
        let opts = TrainOptions { out: Some(dir.to_path_buf()), steps: Some(1), ..Default::default() };
        let e = run(opts).unwrap_err().to_string();
        assert!(e.contains("run.json") && e.contains("not a valid run file"), "{e}");
    }

    #[test]
    fn resuming_without_data_or_run_file_is_an_error() {
        let dir = run_folder("resume");
        std::fs::write(dir.join(CONFIG_FILE), TrainConfig::preset("tiny").unwrap().to_toml().unwrap()).unwrap();
        std::fs::write(dir.join(LAST), b"").unwrap();
        let opts = TrainOptions { out: Some(dir.to_path_buf()), resume: true, ..Default::default() };
        let e = run(opts).unwrap_err().to_string();
        assert!(e.contains("run.json") && e.contains("--data"), "{e}");
    }
}

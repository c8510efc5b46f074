//! A whole training run (`panoster train`): the run folder, the data (the built-in synthetic dataset when
//! none is given), the cached dataset statistics, the training loop with its progress bar, metrics log,
//! periodic validation and checkpoints, Ctrl-C and NaN handling, and `--resume`.
//!
//! Run folder: `config.toml` (the resolved config), `run.json` (data root), `dataset_stats.json`,
//! `metrics.jsonl`, `curves.svg`, `last.safetensors`, `best.safetensors` (best validation PQ) and
//! `scores.json` (the final validation in the `panoster eval --json` format).

use crate::batch::{apply_update, exchange, local_pass};
use crate::bn_recalibration::recalibrate;
use crate::config::TrainConfig;
use crate::curves::{render_svg, CURVES_FILE};
use crate::data::loader::Loader;
use crate::data::{labeled_scans, stats, DatasetStats};
use crate::distributed::{sample_index, shard, GradSync, SingleProcess};
use crate::error::{Result, TrainError};
use crate::metrics::{read_log, MetricsLog, Record, METRICS_FILE};
use crate::network::TrainNetwork;
use crate::state::{init_weights_from, TrainState, BEST, LAST};
use crate::step::StepError;
use crate::validate::{car_rq, record, spread, thing_counts, validate, Validation};
use crate::{interrupt, synth};
use eval::kitti::write_atomic;
use eval::panoptic::Scores;
use indicatif::{ProgressBar, ProgressStyle};
use model::config::Arch;
use model::{Network, PanosterK, PanosterS};
use serde::{Deserialize, Serialize};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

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
    /// The pool all compute runs in (the caller's `--threads` pool; rayon's global pool when `None`). The
    /// loop itself runs on the calling thread, outside the pool, so that waiting for the background loader
    /// never holds a worker the loader needs (with one thread that would deadlock).
    pub pool: Option<Arc<rayon::ThreadPool>>,
    /// Show progress bars (they are drawn only on a terminal anyway).
    pub progress: bool,
    /// Overrides `optim.batch_scans` (scans per step, split between the ranks of a distributed run).
    pub batch_scans: Option<usize>,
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

/// What the run folder remembers besides the config.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct RunInfo {
    /// Dataset root trained on.
    data: PathBuf,
    /// True when it is the built-in synthetic dataset.
    synthetic: bool,
}

const RUN_FILE: &str = "run.json";
const CONFIG_FILE: &str = "config.toml";
const SCORES_FILE: &str = "scores.json";
const NEEDS_OUT: &str = "--resume needs --out RUN_DIR (the run to continue)";

/// `YYYYmmdd-HHMMSS` in UTC, for default run folder names.
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, rem / 60 % 60, rem % 60)
}

/// The synthetic dataset of `cfg`: its folder under `cache` and the simulator's config.
pub fn synthetic_dataset(cfg: &TrainConfig, cache: &Path) -> (PathBuf, synth::SynthConfig) {
    let s = &cfg.synthetic;
    let sc = synth::SynthConfig {
        seed: s.seed,
        sequences: vec![
            synth::SequenceSpec { sequence: 0, scans: s.train_scans },
            synth::SequenceSpec { sequence: 8, scans: s.valid_scans },
        ],
        scene: synth::SceneConfig::default(),
    };
    let name =
        format!("synthetic-v{}-seed{}-{}x{}", synth::dataset::GENERATOR_VERSION, s.seed, s.train_scans, s.valid_scans);
    (cache.join(name), sc)
}

/// Runs `f` in `pool` (or on the calling thread's default pool).
fn exec<R: Send>(pool: &Option<Arc<rayon::ThreadPool>>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    Ok(write_atomic(path, text.as_bytes())?)
}

/// `value` as pretty JSON for the run folder's file `name`.
fn to_json(value: &impl serde::Serialize, name: &str) -> Result<String> {
    serde_json::to_string_pretty(value).map_err(|e| TrainError::json(format!("{name}: cannot write"), e))
}

/// The config of a new run (preset, file, command-line overrides) or of the run being resumed.
fn resolve_config(opts: &TrainOptions, run_dir: Option<&Path>) -> Result<TrainConfig> {
    let mut cfg = if opts.resume {
        if opts.preset.is_some() || opts.config.is_some() || opts.seed.is_some() {
            return Err(TrainError::Usage(
                "--resume continues a run with the config saved in its folder: drop --preset, --config and --seed \
                 (only --steps may change)"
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

fn dry_run(cfg: &TrainConfig, opts: &TrainOptions) -> Result<Outcome> {
    println!("# panoster train --dry-run: preset '{}'", cfg.preset);
    if cfg.model.arch == Arch::Salsanext {
        let s = model::PanosterS::<f32>::new(&cfg.salsanext, cfg.run.seed)?;
        println!("# network: PanosterS (SalsaNext) on {} x {} range images", cfg.salsanext.height, cfg.salsanext.width);
        println!("# parameters: {} trainable scalars", s.num_parameters());
        println!("# buffers (batch-norm statistics): {} scalars", s.params().num_buffer());
    } else {
        let model = model::PanosterK::<f32>::new(&cfg.model, cfg.run.seed)?;
        println!("# parameters: {} trainable scalars", model.num_parameters());
        println!("# buffers (batch-norm statistics, kernel points): {} scalars", model.params().num_buffer());
        let running: usize = model
            .params()
            .named_tensors()
            .into_iter()
            .filter(|(name, _)| name.ends_with(".running_mean") || name.ends_with(".running_var"))
            .map(|(_, t)| t.numel())
            .sum();
        let values = model.num_parameters() + running;
        println!(
            "# summed across ranks per step (gradients + batch-norm running statistics): {values} f32 = {:.1} MB",
            values as f64 * 4.0 / 1e6
        );
    }
    match &opts.data {
        Some(d) => println!("# data: {}", d.display()),
        None => println!("# data: the built-in synthetic dataset (made on first use)"),
    }
    println!("{}", cfg.to_toml()?);
    Ok(Outcome { run_dir: PathBuf::new(), step: 0, interrupted: false, scores: None, seconds: 0.0 })
}

/// The data root of the run, making the synthetic dataset if needed.
fn data_root(cfg: &TrainConfig, opts: &TrainOptions, saved: Option<RunInfo>) -> Result<RunInfo> {
    if let Some(d) = &opts.data {
        return Ok(RunInfo { data: d.clone(), synthetic: false });
    }
    if let Some(info) = saved.filter(|i| !i.synthetic) {
        return Ok(info);
    }
    let cache = opts.cache_dir.clone().unwrap_or_else(|| PathBuf::from(".panoster-cache"));
    let (dir, sc) = synthetic_dataset(cfg, &cache);
    println!("data: the built-in synthetic dataset in {} (made once, then reused)", dir.display());
    let summary = exec(&opts.pool, || synth::ensure_dataset(&sc, &dir, opts.progress))?;
    if summary.seconds > 0.0 {
        println!(
            "  made {} scans in {:.1} s ({:.1} scans/s)",
            summary.scans,
            summary.seconds,
            summary.scans_per_second()
        );
    }
    Ok(RunInfo { data: dir, synthetic: true })
}

/// The `run.json` of `run_dir`: `None` when there is none (a new run), an error naming the file when it
/// cannot be read or parsed (never treated as absent).
fn saved_run_info(run_dir: &Path) -> Result<Option<RunInfo>> {
    let path = run_dir.join(RUN_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(TrainError::io(path, "cannot read", e)),
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| TrainError::json(format!("{}: not a valid run file", path.display()), e))
}

/// Removes temporary checkpoint files a killed run left behind (`.last.safetensors.tmp<pid>`); the
/// checkpoints themselves are never partial, since they are renamed into place only once complete.
fn remove_stale_temporaries(run_dir: &Path) {
    let Ok(entries) = std::fs::read_dir(run_dir) else { return };
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".safetensors.tmp") {
            let _ = std::fs::remove_file(e.path());
        }
    }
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
    let (rank, lead) = (sync.rank(), sync.rank() == 0);
    if opts.resume && opts.out.is_none() {
        return Err(TrainError::Usage(NEEDS_OUT.into()));
    }
    let cfg = resolve_config(&opts, opts.out.as_deref())?;
    let _ = shard(cfg.optim.batch_scans, sync.ranks(), rank)?;
    if opts.dry_run {
        if !lead {
            return Ok(Outcome { run_dir: PathBuf::new(), step: 0, interrupted: false, scores: None, seconds: 0.0 });
        }
        return dry_run(&cfg, &opts);
    }
    let run_dir =
        opts.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", cfg.preset, utc_stamp())));
    let last_path = run_dir.join(LAST);
    if !opts.resume && last_path.exists() {
        return Err(TrainError::file(
            &run_dir,
            "already holds a run: pass --resume to continue it, or choose another --out",
        ));
    }
    if opts.resume && !last_path.exists() {
        return Err(TrainError::file(last_path, "no checkpoint to resume from"));
    }
    // A default run folder has the start time in its name: every rank takes rank 0's.
    let run_dir = PathBuf::from(
        String::from_utf8(sync.share_from_rank0(run_dir.to_string_lossy().as_bytes())?)
            .map_err(|source| TrainError::Utf8 { what: "the run folder's name from rank 0", source })?,
    );
    if lead {
        std::fs::create_dir_all(&run_dir).map_err(|e| TrainError::io(&run_dir, "cannot create", e))?;
        remove_stale_temporaries(&run_dir);
    }
    let saved = saved_run_info(&run_dir)?;
    if opts.resume && opts.data.is_none() && saved.is_none() {
        // Without it the run would silently continue on the synthetic dataset.
        return Err(TrainError::file(
            run_dir.join(RUN_FILE),
            "missing, so the data this run trained on is unknown: pass --data to resume it",
        ));
    }
    // Rank 0 makes the synthetic dataset (if needed) before the others look for it.
    if !lead {
        sync.barrier()?;
    }
    let info = data_root(&cfg, &opts, saved)?;
    if lead {
        sync.barrier()?;
        write_text(&run_dir.join(CONFIG_FILE), &cfg.to_toml()?)?;
        write_text(&run_dir.join(RUN_FILE), &to_json(&info, RUN_FILE)?)?;
    }
    let (train_scans, skipped) = labeled_scans(&info.data, &cfg.data.train_split)?;
    let (valid_scans, vskipped) = labeled_scans(&info.data, &cfg.data.valid_split)?;
    let say = |m: String| {
        if lead {
            println!("{m}")
        }
    };
    say(format!(
        "run folder: {}\ntraining on {} scans (split '{}'), validating on {} (split '{}')",
        run_dir.display(),
        train_scans.len(),
        cfg.data.train_split,
        valid_scans.len(),
        cfg.data.valid_split
    ));
    if skipped + vskipped > 0 {
        say(format!(
            "  note: scans without a label file are skipped ({skipped} in training, {vskipped} in validation)"
        ));
    }
    if sync.ranks() > 1 {
        say(format!(
            "data parallel: {} ranks, {} scans per step ({} per rank), gradients summed in rank order",
            sync.ranks(),
            cfg.optim.batch_scans,
            cfg.optim.batch_scans / sync.ranks()
        ));
    }
    let data = RunData { run_dir, info, train_scans, valid_scans, start };
    match cfg.model.arch {
        Arch::Kpconv => train_arch::<PanosterK<f32>>(&opts, sync, &cfg, data),
        Arch::Salsanext => train_arch::<PanosterS<f32>>(&opts, sync, &cfg, data),
    }
}

/// The run folder and the data of a run, once resolved.
struct RunData {
    run_dir: PathBuf,
    info: RunInfo,
    train_scans: Vec<eval::kitti::ScanRef>,
    valid_scans: Vec<eval::kitti::ScanRef>,
    start: Instant,
}

/// The rest of a run, for the architecture `M`: the state (new, from `--init-from` or resumed), the loop,
/// the curves.
fn train_arch<M: TrainNetwork>(
    opts: &TrainOptions,
    sync: &dyn GradSync,
    cfg: &TrainConfig,
    data: RunData,
) -> Result<Outcome> {
    let RunData { run_dir, info, train_scans, valid_scans, start } = data;
    let lead = sync.rank() == 0;
    let say = |m: String| {
        if lead {
            println!("{m}")
        }
    };
    let last_path = run_dir.join(LAST);
    let (mut state, stats) = if opts.resume {
        let (s, st) = exec(&opts.pool, || TrainState::<M>::load(&last_path, cfg))?;
        say(format!("resuming from {} at step {}", last_path.display(), s.step));
        (s, st)
    } else {
        let st = shared_stats(opts, sync, &run_dir, &info, &train_scans, cfg)?;
        if lead && st.unknown_ids > 0 {
            println!(
                "  warning: {} labelled points have raw ids outside the SemanticKITTI table (ignored)",
                st.unknown_ids
            );
        }
        let mut state = exec(&opts.pool, || TrainState::<M>::new(cfg))?;
        if let Some(p) = &opts.init_from {
            init_weights_from(p, &mut state.model)?;
            println!("network weights from {}", p.display());
        }
        (state, st)
    };
    say(format!(
        "{} preset '{}': {} parameters; {} steps of {} scan(s), lr {} per step (optimizer {:?})",
        M::NAME,
        cfg.preset,
        state.model.num_parameters(),
        cfg.run.steps,
        cfg.optim.batch_scans,
        cfg.optim.lr,
        cfg.optim.optimizer
    ));
    let mut log = if lead { Some(MetricsLog::open(&run_dir, opts.resume.then_some(state.step))?) } else { None };
    interrupt::install()?;
    interrupt::clear();
    let outcome = train_loop(&mut state, cfg, &stats, &run_dir, &train_scans, &valid_scans, log.as_mut(), opts, sync);
    if lead {
        if let Ok(records) = read_log(&run_dir.join(METRICS_FILE)) {
            let _ = write_text(&run_dir.join(CURVES_FILE), &render_svg(&records));
        }
    }
    let (interrupted, scores) = outcome?;
    Ok(Outcome { run_dir, step: state.step, interrupted, scores, seconds: start.elapsed().as_secs_f64() })
}

/// The dataset statistics, computed (or read from the run folder's cache) by rank 0 and sent to the others,
/// so every rank builds the same pyramids without writing the cache itself.
fn shared_stats(
    opts: &TrainOptions,
    sync: &dyn GradSync,
    run_dir: &Path,
    info: &RunInfo,
    train_scans: &[eval::kitti::ScanRef],
    cfg: &TrainConfig,
) -> Result<DatasetStats> {
    let mut text = Vec::new();
    if sync.rank() == 0 {
        let (st, c) =
            exec(&opts.pool, || stats::load_or_compute(run_dir, &info.data, train_scans, cfg, opts.progress))?;
        if c {
            let per_scan = match cfg.model.arch {
                model::config::Arch::Kpconv => "points per scan after subsampling",
                model::config::Arch::Salsanext => "valid pixels per scan",
            };
            println!("dataset statistics: neighbour limits {:?}, {:.0} {per_scan}", st.neighbor_limits, st.mean_points);
        }
        text = serde_json::to_vec(&st).map_err(|e| TrainError::json("dataset statistics for the other ranks", e))?;
        if sync.ranks() == 1 {
            return Ok(st);
        }
    }
    let bytes = sync.share_from_rank0(&text)?;
    serde_json::from_slice(&bytes).map_err(|e| TrainError::json("dataset statistics from rank 0", e))
}

fn bar_style() -> ProgressStyle {
    ProgressStyle::with_template("{bar:28} {pos}/{len} {msg} | ETA {eta}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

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

#[allow(clippy::too_many_arguments)]
fn train_loop<M: TrainNetwork>(
    state: &mut TrainState<M>,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    run_dir: &Path,
    train_scans: &[eval::kitti::ScanRef],
    valid_scans: &[eval::kitti::ScanRef],
    mut log: Option<&mut MetricsLog>,
    opts: &TrainOptions,
    sync: &dyn GradSync,
) -> Result<(bool, Option<Scores>)> {
    let lead = sync.rank() == 0;
    let last_path = run_dir.join(LAST);
    let total = cfg.run.steps;
    let terminal = opts.progress && std::io::stderr().is_terminal();
    let bar = if terminal { ProgressBar::new(total) } else { ProgressBar::hidden() };
    bar.set_style(bar_style());
    bar.set_position(state.step);
    bar.reset_eta();
    let say = |m: String| if terminal { bar.println(m) } else { println!("{m}") };
    let text_every = (total / 20).max(1);
    // This rank's slots of every step's batch, as sample indices in the order they are trained on.
    let batch = cfg.optim.batch_scans;
    let slots = shard(batch, sync.ranks(), sync.rank())?;
    let local_scans = slots.len();
    let indices = (state.step..total).flat_map(move |s| slots.clone().map(move |b| sample_index(s, b, batch)));
    let (scans, shared_cfg, shared_stats) = (train_scans.to_vec(), cfg.clone(), stats.clone());
    let make = move |i| M::train_sample(&scans, &shared_cfg, &shared_stats, i);
    let mut loader = Loader::from_fn(make, cfg.data.prefetch.max(batch), indices, opts.pool.clone());
    let mut saved_step = if opts.resume { Some(state.step) } else { None };
    let periodic = spread(valid_scans, cfg.run.validate_scans);
    // `spread` takes 0 as "all"; here 0 switches the recalibration off.
    let calibration = match cfg.run.bn_recalibration_scans {
        0 => Vec::new(),
        n => spread(train_scans, n),
    };
    let started = Instant::now();
    let first = state.step;
    while state.step < total {
        // A sample that cannot be read is this rank's failure of the step, told to the others below.
        let samples: Result<Vec<_>> = (0..local_scans).map(|_| loader.next_sample()).collect();
        let start = Instant::now();
        let local = match samples {
            Ok(samples) => exec(&opts.pool, || local_pass(state, &samples, cfg, stats)),
            Err(e) => Err(StepError::Other(e.within(format!("step {}", state.step + 1)))),
        };
        let summed = exchange(local, sync, state.step + 1);
        let rec = match summed.and_then(|sum| exec(&opts.pool, || apply_update(state, sum, cfg, start))) {
            Ok(r) => r,
            Err(StepError::NonFinite(m)) => {
                bar.abandon();
                let kept = match saved_step {
                    Some(s) => format!("the last checkpoint {} (step {s}) is intact", last_path.display()),
                    None => "no checkpoint had been written yet".into(),
                };
                return Err(TrainError::NonFinite(format!("{m}; {kept}. Try a lower optim.lr or check the data.")));
            }
            Err(StepError::Other(e)) => return Err(e),
        };
        if let Some(log) = log.as_deref_mut() {
            log.append(&Record::Train(rec.clone()))?;
        }
        let step = state.step;
        let pts = rec.points as f64 / rec.seconds.max(1e-9);
        bar.set_message(format!("{} {:.1}k pts/s", rec.loss_summary(), pts / 1000.0));
        bar.set_position(step);
        if !terminal && opts.progress && (step.is_multiple_of(text_every) || step == first + 1) {
            let per = started.elapsed().as_secs_f64() / (step - first) as f64;
            println!(
                "step {step}/{total}: {} {:.1}k pts/s ETA {:.0} s",
                rec.loss_summary(),
                pts / 1000.0,
                per * (total - step) as f64
            );
        }
        let last_step = step == total;
        if cfg.run.validate_every > 0 && step.is_multiple_of(cfg.run.validate_every) && !last_step {
            // Every rank recalibrates (the running statistics must stay identical); rank 0 validates.
            exec(&opts.pool, || recalibrate(&mut state.model, cfg, stats, &calibration))?;
            if lead {
                let v = exec(&opts.pool, || validate(&state.model, cfg, stats, &periodic, false))?;
                say(scores_line(step, &v));
                if let Some(log) = log.as_deref_mut() {
                    log.append(&Record::Valid(record(step, &v)))?;
                }
                keep_best(state, cfg, stats, run_dir, &v.scores, step, &say)?;
            }
        }
        if interrupted_anywhere(sync)? {
            if lead {
                exec(&opts.pool, || state.save(&last_path, cfg, stats, None))?;
            }
            bar.abandon();
            if lead {
                println!(
                    "interrupted: checkpoint written at step {step} to {}; continue with --resume --out {}",
                    last_path.display(),
                    run_dir.display()
                );
            }
            return Ok((true, None));
        }
        if step.is_multiple_of(cfg.run.checkpoint_every) && !last_step {
            if lead {
                state.save(&last_path, cfg, stats, None)?;
            }
            saved_step = Some(step);
        }
    }
    drop(loader);
    bar.finish_and_clear();
    exec(&opts.pool, || recalibrate(&mut state.model, cfg, stats, &calibration))?;
    if !lead {
        return Ok((false, None));
    }
    let v = exec(&opts.pool, || validate(&state.model, cfg, stats, valid_scans, opts.progress))?;
    println!("{}", scores_line(state.step, &v));
    if let Some(log) = log {
        log.append(&Record::Valid(record(state.step, &v)))?;
    }
    let s = v.scores;
    keep_best(state, cfg, stats, run_dir, &s, state.step, &|m| println!("{m}"))?;
    let json = s.to_json();
    state.save(&last_path, cfg, stats, Some(&json))?;
    write_text(&run_dir.join(SCORES_FILE), &to_json(&json, SCORES_FILE)?)?;
    Ok((false, Some(s)))
}

/// Whether Ctrl-C reached any rank (all ranks stop at the same step; one process asks nobody).
fn interrupted_anywhere(sync: &dyn GradSync) -> Result<bool> {
    let here = interrupt::requested();
    if sync.ranks() == 1 {
        return Ok(here);
    }
    let all = sync.all_gather_bytes(&[here as u8])?;
    Ok(all.iter().any(|b| b.first() == Some(&1)))
}

/// Saves `best.safetensors` when `s` beats the best PQ so far.
fn keep_best<M: TrainNetwork>(
    state: &mut TrainState<M>,
    cfg: &TrainConfig,
    stats: &crate::data::DatasetStats,
    run_dir: &Path,
    s: &Scores,
    step: u64,
    say: &dyn Fn(String),
) -> Result<()> {
    if state.best.is_none_or(|(pq, _)| s.pq > pq) {
        state.best = Some((s.pq, step));
        state.save(&run_dir.join(BEST), cfg, stats, Some(&s.to_json()))?;
        say(format!("  new best PQ {:.3}: {}", s.pq, run_dir.join(BEST).display()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run folder under the temporary directory, empty.
    fn run_folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("panoster-run-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_corrupt_run_file_is_an_error_naming_it() {
        let dir = run_folder("corrupt");
        std::fs::write(dir.join(RUN_FILE), "{\"data\": ").unwrap();
        let opts = TrainOptions { out: Some(dir.clone()), steps: Some(1), ..Default::default() };
        let e = run(opts).unwrap_err().to_string();
        assert!(e.contains("run.json") && e.contains("not a valid run file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resuming_without_data_or_run_file_is_an_error() {
        let dir = run_folder("resume");
        std::fs::write(dir.join(CONFIG_FILE), TrainConfig::tiny().to_toml().unwrap()).unwrap();
        std::fs::write(dir.join(LAST), b"").unwrap();
        let opts = TrainOptions { out: Some(dir.clone()), resume: true, ..Default::default() };
        let e = run(opts).unwrap_err().to_string();
        assert!(e.contains("run.json") && e.contains("--data"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! `panoster train`: trains PanosterK or PanosterS (see `train::run` for the run folder and what it holds).

use crate::error::Result;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `panoster train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Dataset root in the SemanticKITTI layout; without it the built-in synthetic dataset is made once
    /// (into --cache) and used.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Preset of every hyper-parameter (`presets/*.toml`): `tiny` (the default), `paper`, `tiny-s`,
    /// `paper-s`, or `tiny-real` (a fine-tune on a few real scans with --init-from); `--dry-run` prints it.
    #[arg(long)]
    pub preset: Option<String>,
    /// TOML file of hyper-parameters merged over the preset (see `--dry-run` for every key).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder (default: runs/<preset>-<UTC date-time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Training steps (overrides run.steps).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of the initialisation, scan order and augmentation (overrides run.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue the run in --out from its last checkpoint (same losses, bit for bit, with the same threads).
    #[arg(long)]
    pub resume: bool,
    /// Print the memory estimate of a step, the parameter count and the resolved config, then exit.
    #[arg(long)]
    pub dry_run: bool,
    /// Start from the network weights of another run's checkpoint (same architecture; the optimiser and
    /// the step start fresh): e.g. panoptic fine-tuning after a semantic pre-training run trained with
    /// `loss.impurity = 0` and `loss.fragmentation = 0`.
    #[arg(long)]
    pub init_from: Option<PathBuf>,
    /// Folder of the synthetic dataset cache.
    #[arg(long, default_value = ".panoster-cache")]
    pub cache: PathBuf,
    /// Where the GEMMs run: cpu, cuda, or auto (cuda when this build has the `cuda` feature and a GPU
    /// answers, else cpu with a one-line notice).
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// No progress bars or per-step lines (the summary is still printed).
    #[arg(long)]
    pub quiet: bool,
    /// Scans per step (overrides optim.batch_scans); under mpirun they are split between the ranks.
    #[arg(long)]
    pub batch_scans: Option<usize>,
    /// Train even when the memory estimate of a step (see --dry-run) exceeds the memory this machine has
    /// available: a warning instead of the refusal.
    #[arg(long)]
    pub skip_memory_check: bool,
    /// Validate on this split (`08`, `valid`, ...; overrides data.valid_split), which must then hold
    /// labelled scans.
    #[arg(long)]
    pub valid_split: Option<String>,
    /// Run as one rank of an MPI job (automatic when started by mpirun; needs the `mpi` feature).
    #[arg(long)]
    pub mpi: bool,
}

/// Runs `panoster train`.
pub fn run(args: TrainArgs) -> Result<()> {
    crate::cmd::select_device(&args.device)?;
    let pool = crate::cmd::thread_pool(args.threads)?;
    let opts = train::run::TrainOptions {
        data: args.data,
        preset: args.preset,
        config: args.config,
        out: args.out,
        steps: args.steps,
        seed: args.seed,
        resume: args.resume,
        dry_run: args.dry_run,
        init_from: args.init_from,
        cache_dir: Some(args.cache),
        progress: !args.quiet,
        batch_scans: args.batch_scans,
        skip_memory_check: args.skip_memory_check,
        valid_split: args.valid_split,
    };
    // The whole run, MPI's set-up and calls included, on one worker of the pool: the thread that
    // initialises MPI is the one that calls it.
    let Some(o) = pool.install(|| run_distributed_or_not(opts, args.mpi))? else {
        return Ok(());
    };
    if o.run_dir.as_os_str().is_empty() {
        return Ok(());
    }
    match &o.scores {
        Some(s) => println!(
            "done: {} steps in {:.1} min; final validation PQ {:.3}, PQ-dagger {:.3}, RQ_th {:.3}, SQ {:.3}, mIoU {:.3}\n\
             run folder {} (curves.svg, metrics.jsonl, last/best.safetensors, scores.json)",
            o.step,
            o.seconds / 60.0,
            s.pq,
            s.pq_dagger,
            s.rq_th,
            s.sq,
            s.miou,
            o.run_dir.display()
        ),
        None if !o.interrupted => println!(
            "done: {} steps in {:.1} min, without validation; the network: {}",
            o.step,
            o.seconds / 60.0,
            o.run_dir.join(train::state::LAST).display()
        ),
        None => println!("stopped at step {} after {:.1} min; run folder {}", o.step, o.seconds / 60.0, o.run_dir.display()),
    }
    Ok(())
}

/// Whether the environment says this process is one of several MPI ranks (`mpirun -np R` with R > 1).
#[cfg(not(feature = "mpi"))]
fn mpi_world_size() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"].iter().find_map(|v| std::env::var(v).ok()?.trim().parse().ok())
}

/// Trains in this process, or as one rank of an MPI job when asked (`--mpi`) or started by mpirun. `None`
/// on ranks other than 0, which print nothing on success.
#[cfg(feature = "mpi")]
fn run_distributed_or_not(opts: train::run::TrainOptions, flag: bool) -> Result<Option<train::run::Outcome>> {
    use train::distributed::mpi::{initialize, launched_by_mpirun};
    use train::distributed::GradSync;
    if !(flag || launched_by_mpirun()) {
        return Ok(train::run::run(opts).map(Some)?);
    }
    let job = initialize()?;
    let rank = job.sync.rank();
    match train::run::run_with(opts, &job.sync) {
        Ok(o) => Ok((rank == 0).then_some(o)),
        Err(e) => {
            // MPI_Abort, not MPI_Finalize: a rank that merely returned would leave the others waiting in
            // their next collective call. A failure every rank agrees on (a NaN, a bad scan: the step's
            // status exchange) is printed by rank 0, which aborts at once; the other ranks wait a moment
            // first, so they speak (and abort) only when rank 0 did not.
            if rank == 0 {
                eprintln!("error: {}", crate::error::one_line(&e));
            } else {
                std::thread::sleep(std::time::Duration::from_secs(5));
                eprintln!("error: {}", e.to_string().lines().next().unwrap_or("stopped"));
            }
            job.sync.abort(1)
        }
    }
}

/// Trains in this process; refuses to run as R independent copies under `mpirun -np R` without MPI.
#[cfg(not(feature = "mpi"))]
fn run_distributed_or_not(opts: train::run::TrainOptions, flag: bool) -> Result<Option<train::run::Outcome>> {
    match mpi_world_size() {
        _ if flag => Err(crate::error::CliError::Usage(
            "--mpi: this panoster was built without MPI; rebuild with `cargo build --release --features mpi`".into(),
        )),
        Some(n) if n > 1 => Err(crate::error::CliError::Usage(format!(
            "started as one of {n} MPI ranks, but this panoster was built without MPI: the ranks would train \
             {n} independent copies into one folder. Rebuild with `cargo build --release --features mpi`"
        ))),
        _ => Ok(train::run::run(opts).map(Some)?),
    }
}

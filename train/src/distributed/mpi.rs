//! [`GradSync`] over MPI (the `mpi` cargo feature; rsmpi over the system's OpenMPI).
//!
//! The fixed-order sum: the gradient vector is cut into R fixed buckets ([`super::bucket`]), bucket j
//! owned by rank j. An `MPI_Alltoallv` sends every rank's bucket j to rank j (a reduce-scatter without the
//! reduction), rank j adds the R copies it received in rank order ([`super::sum_in_rank_order`]), and an
//! `MPI_Allgatherv` gives every rank every summed bucket. Each rank sends and receives `2 (R - 1) / R` of
//! the vector per step, as a ring all-reduce does, but the order of the additions is ours, not the MPI
//! library's.
//!
//! No hang: a rank that dies (a signal, an exit without `MPI_Finalize`) makes `mpirun` end the whole job;
//! a rank that stops answering is caught by a watchdog: when one collective call waits longer than
//! `PANOSTER_SYNC_TIMEOUT_S` seconds (default 1800; 0 switches it off), the waiting rank prints what it
//! was waiting for and aborts, and `mpirun` ends the job. Checkpoints are renamed into place only once
//! complete, so the last one stays intact.

use super::{bucket, sum_in_rank_order, GradSync, SyncError};
use crate::error::{Result, TrainError};
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::CommunicatorCollectives;
use mpi::Count;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The environment variable of the watchdog's limit, seconds.
pub(crate) const TIMEOUT_VAR: &str = "PANOSTER_SYNC_TIMEOUT_S";

/// What a collective call is waiting for, and since when (read by the watchdog).
type Pending = Arc<Mutex<Option<(Instant, &'static str)>>>;

/// An initialised MPI job: the sync over `MPI_COMM_WORLD`; dropping it finalises MPI.
pub struct MpiJob {
    /// The gradient sync over all ranks.
    pub sync: MpiSync,
    // Declared last so that it is dropped (MPI_Finalize) after the communicator.
    _universe: mpi::environment::Universe,
}

/// Initialises MPI (`MPI_Init`) and the sync over all ranks.
pub fn initialize() -> Result<MpiJob> {
    let universe =
        mpi::initialize().ok_or_else(|| TrainError::invalid("MPI", "already initialised in this process"))?;
    let sync = MpiSync::new(universe.world())?;
    Ok(MpiJob { sync, _universe: universe })
}

/// The ranks of `MPI_COMM_WORLD`.
pub struct MpiSync {
    world: SimpleCommunicator,
    rank: usize,
    ranks: usize,
    pending: Pending,
}

impl std::fmt::Debug for MpiSync {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MpiSync {{ rank: {}, ranks: {} }}", self.rank, self.ranks)
    }
}

/// True when this process was started by `mpirun`/`mpiexec` (OpenMPI, MPICH/PMI or PMIx variables).
pub fn launched_by_mpirun() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"].iter().any(|v| std::env::var_os(v).is_some())
}

impl MpiSync {
    /// Wraps the world communicator of an initialised MPI universe and starts the watchdog.
    pub(crate) fn new(world: SimpleCommunicator) -> Result<MpiSync> {
        let rank = world.rank() as usize;
        let ranks = world.size() as usize;
        let limit = match std::env::var(TIMEOUT_VAR) {
            Ok(v) => v
                .trim()
                .parse::<u64>()
                .map_err(|e| TrainError::parse(format!("{TIMEOUT_VAR}={v}: not a number of seconds"), e))?,
            Err(_) => 1800,
        };
        let pending: Pending = Arc::new(Mutex::new(None));
        if limit > 0 {
            let watched = pending.clone();
            std::thread::Builder::new()
                .name("panoster-sync-watchdog".into())
                .spawn(move || watchdog(watched, (rank, ranks), Duration::from_secs(limit)))
                .map_err(|source| TrainError::Spawn { what: "the sync watchdog", source })?;
        }
        Ok(MpiSync { world, rank, ranks, pending })
    }

    /// Runs the collective `f`, watched by the watchdog as `what`.
    fn watched<R>(&self, what: &'static str, f: impl FnOnce() -> R) -> R {
        if let Ok(mut p) = self.pending.lock() {
            *p = Some((Instant::now(), what));
        }
        let r = f();
        if let Ok(mut p) = self.pending.lock() {
            *p = None;
        }
        r
    }

    /// Aborts every rank of the job with `code` (`MPI_Abort`).
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

/// The ranks other than `rank` of a job of `ranks`, as a message names them: a collective cannot tell
/// which of them is missing, but in a job of two that is the other one.
fn others(rank: usize, ranks: usize) -> String {
    let list: Vec<String> = (0..ranks).filter(|&r| r != rank).map(|r| r.to_string()).collect();
    match list.len() {
        1 => format!("rank {}", list[0]),
        _ => format!("ranks {} (one of them)", list.join(", ")),
    }
}

fn watchdog(pending: Pending, (rank, ranks): (usize, usize), limit: Duration) {
    let from = others(rank, ranks);
    loop {
        std::thread::sleep(Duration::from_secs(1));
        let late = pending.lock().ok().and_then(|p| *p).filter(|(since, _)| since.elapsed() > limit);
        if let Some((_, what)) = late {
            eprintln!(
                "error: rank {rank}: no answer from {from} for {} s while {what}: a rank hangs or died; \
                 stopping the job (the last checkpoint is intact; raise {TIMEOUT_VAR} if steps or validations \
                 legitimately take longer)",
                limit.as_secs()
            );
            std::process::abort();
        }
    }
}

fn count(n: usize, what: &str) -> Result<Count, SyncError> {
    Count::try_from(n).map_err(|_| SyncError(format!("{what}: {n} elements exceed MPI's count limit")))
}

impl GradSync for MpiSync {
    fn rank(&self) -> usize {
        self.rank
    }

    fn ranks(&self) -> usize {
        self.ranks
    }

    fn sum_in_rank_order(&self, values: &mut [f32]) -> Result<(), SyncError> {
        let (n, r) = (values.len(), self.ranks);
        if r == 1 || n == 0 {
            return Ok(());
        }
        let buckets: Vec<_> = (0..r).map(|j| bucket(n, r, j)).collect();
        let counts: Vec<Count> = buckets.iter().map(|b| count(b.len(), "gradient bucket")).collect::<Result<_, _>>()?;
        let displs: Vec<Count> = buckets.iter().map(|b| count(b.start, "gradient offset")).collect::<Result<_, _>>()?;
        let mine = buckets[self.rank].len();
        let recv_counts = vec![count(mine, "gradient bucket")?; r];
        let recv_displs: Vec<Count> = (0..r).map(|i| count(i * mine, "gradient offset")).collect::<Result<_, _>>()?;
        // One spare element each: OpenMPI rejects a send and a receive buffer at the same address, which two
        // empty vectors (the same dangling pointer) would be when there are fewer values than ranks.
        let mut received = vec![0f32; mine * r + 1];
        self.watched("exchanging gradient buckets (all-to-all)", || {
            let send = Partition::new(&values[..], &counts[..], &displs[..]);
            let mut recv = PartitionMut::new(&mut received[..mine * r], &recv_counts[..], &recv_displs[..]);
            self.world.all_to_all_varcount_into(&send, &mut recv);
        });
        let parts: Vec<&[f32]> = (0..r).map(|i| &received[i * mine..(i + 1) * mine]).collect();
        let mut summed = vec![0f32; mine + 1];
        sum_in_rank_order(&parts, &mut summed[..mine]);
        self.watched("gathering the summed buckets (all-gather)", || {
            let mut all = PartitionMut::new(values, &counts[..], &displs[..]);
            self.world.all_gather_varcount_into(&summed[..mine], &mut all);
        });
        Ok(())
    }

    fn all_gather_bytes(&self, local: &[u8]) -> Result<Vec<Vec<u8>>, SyncError> {
        let r = self.ranks;
        let mut lens = vec![0 as Count; r];
        let mine = count(local.len(), "message")?;
        self.watched("waiting for the other ranks' step reports", || self.world.all_gather_into(&mine, &mut lens[..]));
        let mut displs = Vec::with_capacity(r);
        let mut at: usize = 0;
        for &l in &lens {
            displs.push(count(at, "message offset")?);
            at += usize::try_from(l).map_err(|_| SyncError(format!("negative message length {l}")))?;
        }
        // Distinct addresses even when empty (see `sum_in_rank_order`): a spare byte, a stack pad.
        let mut buf = vec![0u8; at + 1];
        let pad = [0u8; 1];
        let send = if local.is_empty() { &pad[..0] } else { local };
        self.watched("receiving the other ranks' step reports", || {
            let mut all = PartitionMut::new(&mut buf[..at], &lens[..], &displs[..]);
            self.world.all_gather_varcount_into(send, &mut all);
        });
        Ok((0..r)
            .map(|i| {
                let s = displs[i] as usize;
                buf[s..s + lens[i] as usize].to_vec()
            })
            .collect())
    }
}

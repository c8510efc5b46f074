//! The subcommands, one file each; the library crates do the work.

pub mod eval;
pub mod infer;
pub mod synth;
pub mod train;
pub mod view;

/// A rayon pool with `threads` workers (all cores when `None`), so that every subcommand honours `--threads`.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, String> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err("--threads must be at least 1".into());
        }
        b = b.num_threads(n);
    }
    b.build().map_err(|e| format!("cannot start {threads:?} threads: {e}"))
}

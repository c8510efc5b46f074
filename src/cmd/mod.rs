//! The subcommands, one file each; the library crates do the work.

use crate::error::{CliError, Result};
pub mod bench;
pub mod eval;
pub mod infer;
pub mod synth;
pub mod train;
pub mod view;

/// A rayon pool with `threads` workers (all cores when `None`), so that every subcommand honours `--threads`.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(CliError::Usage("--threads must be at least 1".into()));
        }
        b = b.num_threads(n);
    }
    b.build()
        .map_err(|source| CliError::Threads { threads: threads.map_or("all cores".into(), |n| n.to_string()), source })
}

/// Applies `--device cpu|cuda|auto`: `cuda` fails cleanly when unavailable; `auto` uses CUDA when this
/// build has it and a GPU answers, else the CPU (with a one-line notice in CUDA builds).
pub fn select_device(name: &str) -> Result<autograd::Device> {
    match name {
        "auto" => Ok(autograd::device::set_auto()),
        other => {
            let d: autograd::Device = other.parse().map_err(|e| CliError::within("--device", e))?;
            autograd::device::set(d).map_err(|e| CliError::within(format!("--device {other}"), e))?;
            Ok(d)
        }
    }
}

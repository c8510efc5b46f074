//! The subcommands, one file each; the library crates do the work.

use crate::error::{CliError, Result};
pub mod bench;
pub mod eval;
pub mod infer;
pub mod synth;
pub mod train;
pub mod view;

/// How many times the cores `--threads` may ask for: past it the workers only fight over the cores (1,000
/// threads on 2 cores turned a 1.4 s inference into minutes), so it is refused.
pub const MAX_THREADS_PER_CORE: usize = 4;

/// The cores this process may run on (its affinity and cgroup quota, as the standard library reads them).
fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Checks `--threads n` against `cores`: at least 1, at most [`MAX_THREADS_PER_CORE`] times the cores;
/// above the cores, the warning to print.
pub fn check_threads(n: usize, cores: usize) -> Result<Option<String>> {
    if n == 0 {
        return Err(CliError::Usage("--threads must be at least 1".into()));
    }
    let most = MAX_THREADS_PER_CORE * cores;
    if n > most {
        return Err(CliError::Usage(format!(
            "--threads {n}: this machine has {cores} core(s); at most {most} ({MAX_THREADS_PER_CORE}x the cores) \
             are allowed, and {cores} is fastest"
        )));
    }
    Ok((n > cores).then(|| {
        format!("warning: --threads {n} is more than the {cores} core(s) of this machine; the threads will share them")
    }))
}

/// A rayon pool with `threads` workers (all cores when `None`), so that every subcommand honours `--threads`.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if let Some(w) = check_threads(n, available_cores())? {
            eprintln!("{w}");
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_above_the_cores_warn_and_above_four_times_are_refused() {
        assert!(check_threads(2, 2).unwrap().is_none());
        let w = check_threads(3, 2).unwrap().unwrap();
        assert!(w.contains("--threads 3") && w.contains("2 core(s)"), "{w}");
        assert!(check_threads(8, 2).unwrap().is_some());
        let e = check_threads(9, 2).unwrap_err().to_string();
        assert!(e.contains("--threads 9") && e.contains("at most 8"), "{e}");
        assert!(check_threads(0, 2).unwrap_err().to_string().contains("at least 1"));
    }
}

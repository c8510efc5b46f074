//! Ctrl-C (SIGINT) handling for training: the first interrupt raises a flag that the training loop checks
//! after each step (it then writes a checkpoint and exits cleanly); a second one exits at once (a checkpoint
//! being written is still safe: checkpoints are written to a temporary file and renamed).

use crate::error::{Result, TrainError};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, OnceLock};

static INTERRUPTS: AtomicU32 = AtomicU32::new(0);
static FLAG: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<Result<(), Arc<ctrlc::Error>>> = OnceLock::new();

/// Installs the handler (once per process; later calls return the first result).
pub(crate) fn install() -> Result<()> {
    INSTALLED
        .get_or_init(|| {
            ctrlc::set_handler(|| {
                if INTERRUPTS.fetch_add(1, Ordering::SeqCst) >= 1 {
                    eprintln!("\nsecond interrupt: exiting now (the last checkpoint on disk is intact)");
                    std::process::exit(130);
                }
                FLAG.store(true, Ordering::SeqCst);
            })
            .map_err(Arc::new)
        })
        .clone()
        .map_err(TrainError::Interrupt)
}

/// True once an interrupt was received.
pub(crate) fn requested() -> bool {
    FLAG.load(Ordering::SeqCst)
}

/// Lowers the flag (a new run in the same process).
pub(crate) fn clear() {
    FLAG.store(false, Ordering::SeqCst);
    INTERRUPTS.store(0, Ordering::SeqCst);
}

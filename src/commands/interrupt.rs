//! Ctrl-C and SIGTERM during long work: the first asks the loop to stop at the next safe point, the second ends the process.
//!
//! Training checks [`requested`] between iterations, where a checkpoint is
//! exact, so an interrupted run resumes bit for bit. SIGTERM is handled the
//! same way because Slurm (and most schedulers) send it before killing a job.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<bool> = OnceLock::new();

/// Installs the handler once per process; `false` if the platform refused
/// (work then simply cannot be interrupted cleanly).
pub fn install() -> bool {
    *INSTALLED.get_or_init(|| {
        ctrlc::set_handler(|| {
            if REQUESTED.swap(true, Ordering::SeqCst) {
                // A second signal: the user does not want to wait for the checkpoint.
                eprintln!("\ninterrupted again: exiting without a checkpoint");
                std::process::exit(130);
            }
            eprintln!("\ninterrupt: finishing this iteration and writing a checkpoint (again to quit now)");
        })
        .is_ok()
    })
}

/// Whether an interrupt has arrived.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

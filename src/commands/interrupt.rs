//! Ctrl-C and SIGTERM during long work: the first asks the loop to stop at the next safe point, the second ends the process.
//!
//! Training checks [`requested`] between iterations, where a checkpoint is
//! exact, so an interrupted run resumes bit for bit. SIGTERM is handled the
//! same way because Slurm (and most schedulers) send it before killing a job.
//! Every exit from the handler first removes the process's registered
//! temporary files ([`gpo_export::temporaries::abandon`]), so an interrupt
//! never leaves `.name.tmp-PID-N` behind or a replaced directory set aside.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<bool> = OnceLock::new();

/// Whether some loop checks [`requested`], so a first signal may wait for it.
static GRACEFUL: AtomicBool = AtomicBool::new(false);

/// While alive, a first signal asks the work to stop at its next safe point
/// (it checks [`requested`]) instead of ending the process.
#[derive(Debug)]
pub struct Graceful(());

impl Drop for Graceful {
    fn drop(&mut self) {
        GRACEFUL.store(false, Ordering::SeqCst);
    }
}

/// Installs the handler (once per process) for work that checks
/// [`requested`] at safe points, for as long as the returned guard lives.
pub fn install() -> Graceful {
    GRACEFUL.store(true, Ordering::SeqCst);
    install_handler();
    Graceful(())
}

/// Installs the handler for any command, at start-up: until [`install`] is
/// called, a signal removes this process's temporary files and exits (130),
/// where the default action would leave them behind.
pub fn install_at_start() -> bool {
    install_handler()
}

fn install_handler() -> bool {
    *INSTALLED.get_or_init(|| {
        ctrlc::set_handler(|| {
            if REQUESTED.swap(true, Ordering::SeqCst) || !GRACEFUL.load(Ordering::SeqCst) {
                // A second signal (the user does not want to wait for the
                // checkpoint), or work with no safe point to stop at: end
                // now, leaving no temporary file behind.
                gpo_export::temporaries::abandon();
                if GRACEFUL.load(Ordering::SeqCst) {
                    eprintln!("\ninterrupted again: exiting without a checkpoint");
                } else {
                    eprintln!("\ninterrupted");
                }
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

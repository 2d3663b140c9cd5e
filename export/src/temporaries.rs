//! The temporary files and directories this process has created and not yet moved into place, so that an exit from a signal handler can remove them (and restore what a replacement had moved aside).
//!
//! Every atomic write here goes through a temporary sibling that is renamed
//! into place. `std::process::exit` runs no destructors, so a second Ctrl-C
//! that ends the process mid-write would leave `.name.tmp-PID-N` behind, or
//! (while [`crate::output::write_dir`] replaces a directory) the old
//! directory moved aside with nothing in its place. Writers register each
//! temporary *while creating it* ([`create`]) and unregister it when it is
//! renamed or removed (dropping the [`Token`]); [`abandon`], called by the
//! signal handler just before it exits, removes every registered temporary,
//! moves set-aside originals back, and keeps the registry locked so that no
//! new temporary can appear before the process is gone.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard};

/// What to undo for one registered path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Undo {
    /// Remove it (a file or a directory).
    Remove(PathBuf),
    /// It holds what was at `to`: move it back if `to` is empty, else remove it.
    Restore { from: PathBuf, to: PathBuf },
}

static REGISTRY: Mutex<Vec<(u64, Undo)>> = Mutex::new(Vec::new());
/// Set by [`abandon`]: the registry stays locked, so tokens must not wait for it.
static ABANDONED: AtomicBool = AtomicBool::new(false);
static NEXT: Mutex<u64> = Mutex::new(0);

fn registry() -> MutexGuard<'static, Vec<(u64, Undo)>> {
    // A panic while holding the lock leaves the list intact: use it.
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

fn next_id() -> u64 {
    let mut n = NEXT.lock().unwrap_or_else(|e| e.into_inner());
    *n += 1;
    *n
}

/// A registered temporary: unregistered when dropped (the writer has renamed
/// or removed it by then).
#[derive(Debug)]
pub struct Token {
    id: u64,
}

impl Drop for Token {
    fn drop(&mut self) {
        if !ABANDONED.load(Ordering::SeqCst) {
            registry().retain(|(id, _)| *id != self.id);
        }
    }
}

/// Runs `make` (which creates a temporary and returns it with its path)
/// holding the registry, and registers the path, so that [`abandon`] either
/// runs before the temporary exists or knows it.
pub fn create<T>(
    make: impl FnOnce() -> std::io::Result<(T, PathBuf)>,
) -> std::io::Result<(T, Token)> {
    let id = next_id();
    let mut r = registry();
    let (value, path) = make()?;
    r.push((id, Undo::Remove(path)));
    Ok((value, Token { id }))
}

/// Registers `from`, which holds what was at `to` until a replacement is in
/// place: [`abandon`] moves it back if `to` is then empty.
pub fn set_aside(from: &Path, to: &Path) -> Token {
    let id = next_id();
    registry().push((
        id,
        Undo::Restore {
            from: from.to_owned(),
            to: to.to_owned(),
        },
    ));
    Token { id }
}

/// Removes every registered temporary and restores every set-aside
/// original, then keeps the registry locked for the rest of the process:
/// for a signal handler that exits next. Returns how many paths it handled.
pub fn abandon() -> usize {
    let mut r = registry();
    ABANDONED.store(true, Ordering::SeqCst);
    let undo: Vec<Undo> = r.drain(..).map(|(_, u)| u).collect();
    // Temporaries first: a half-written replacement goes before the
    // original comes back.
    for u in &undo {
        if let Undo::Remove(p) = u {
            remove(p);
        }
    }
    for u in &undo {
        if let Undo::Restore { from, to } = u {
            if to.exists() {
                remove(from);
            } else {
                let _ = std::fs::rename(from, to);
            }
        }
    }
    // Held until exit: no writer can register (so create) another temporary.
    std::mem::forget(r);
    undo.len()
}

fn remove(p: &Path) {
    if p.is_dir() {
        let _ = std::fs::remove_dir_all(p);
    } else {
        let _ = std::fs::remove_file(p);
    }
}

/// How many temporaries are registered now (for tests).
pub fn registered() -> usize {
    registry().len()
}

//! Temporary files and folders that must not outlive an interruption: while a command writes
//! its results, their temporary copies are registered here; on SIGINT, SIGTERM or SIGHUP they are
//! removed and the program exits with 128 + the signal, having replaced nothing.
//! (`pamexo session` handles its own signals: it must command the safe state first.)

use std::path::{Path, PathBuf};
use std::sync::Mutex;

static PATHS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Registers a temporary path to remove on a signal.
pub fn register(path: &Path) {
    if let Ok(mut p) = PATHS.lock() {
        p.push(path.to_path_buf());
    }
}

/// Forgets a temporary path (it became a result, or it is gone).
pub fn unregister(path: &Path) {
    if let Ok(mut p) = PATHS.lock() {
        p.retain(|x| x != path);
    }
}

/// Installs the handler: a thread waits for SIGINT, SIGTERM or SIGHUP, removes every registered path
/// and exits.
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            let paths = PATHS.lock().map(|p| p.clone()).unwrap_or_default();
            for p in &paths {
                let _ = if p.is_dir() {
                    std::fs::remove_dir_all(p)
                } else {
                    std::fs::remove_file(p)
                };
            }
            crate::console::note!(
                "interrupted: {} temporary file(s) removed; no result was replaced",
                paths.len()
            );
            std::process::exit(128 + sig);
        }
    });
    Ok(())
}

//! Temporary files and folders that must not outlive an interruption: while a command writes
//! its results, their temporary copies are registered here; on SIGINT, SIGTERM or SIGHUP they are
//! removed and the program exits with 128 + the signal, having replaced nothing.
//! (`pamexo session` handles its own signals: it must command the safe state first.)

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, Mutex};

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

/// For the commands that handle their own signals (a session, the device simulator, the
/// console): a flag that SIGINT, SIGTERM and SIGHUP set to their number, so that the command
/// commands the safe state and ends by itself.
pub fn stop_flag() -> Result<Arc<AtomicUsize>, crate::Failure> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let flag = Arc::new(AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM, SIGHUP] {
        signal_hook::flag::register_usize(sig, Arc::clone(&flag), sig as usize)
            .map_err(|e| crate::Failure::run(format!("cannot install the signal handler: {e}")))?;
    }
    Ok(flag)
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

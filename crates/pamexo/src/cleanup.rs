//! Temporary files and folders that must not outlive an interruption: while a command writes
//! its results, their temporary copies are registered here; on SIGINT, SIGTERM or SIGHUP they are
//! removed and the program exits with 128 + the signal, having replaced nothing.
//! (`pamexo session` handles its own signals: it must command the safe state first.)

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, Mutex, Once};

static PATHS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Registers a temporary path to remove on a signal (the first one starts the handler thread).
pub fn register(path: &Path) {
    if let Ok(mut p) = PATHS.lock() {
        p.push(path.to_path_buf());
    }
    REMOVER.call_once(start_remover);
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

/// Held by the handler thread from the signal to its exit.
static EXITING: Mutex<()> = Mutex::new(());

/// Waits for an interruption in progress, which exits the process; returns at once otherwise.
/// Called before the command's own exit, so that an error caused by the removal of its
/// temporary files (a write into a folder that is gone) does not replace the interruption's
/// exit status and message.
pub fn settle() {
    drop(EXITING.lock());
}

/// The plain handlers of [`install`], replaced by the thread at the first [`register`].
static EARLY: Mutex<Vec<signal_hook::SigId>> = Mutex::new(Vec::new());
static REMOVER: Once = Once::new();

/// Installs the handler. Until a temporary path is registered there is nothing to remove, so
/// a plain handler writes the message and exits with 128 + the signal: no thread is started
/// for a command that writes nothing (a thread costs about 0.2 ms of a short run's start).
/// The first [`register`] starts the thread that removes every registered path first.
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut early = EARLY
        .lock()
        .map_err(|_| std::io::Error::other("poisoned"))?;
    for sig in [SIGINT, SIGTERM, SIGHUP] {
        // SAFETY: the action calls only write(2) and _exit(2), both async-signal-safe
        early.push(unsafe { signal_hook::low_level::register(sig, move || exit_early(sig)) }?);
    }
    Ok(())
}

/// A signal before any temporary path exists: say so and exit. Async-signal-safe.
fn exit_early(sig: i32) {
    const MESSAGE: &[u8] = b"interrupted: 0 temporary file(s) removed; no result was replaced\n";
    // SAFETY: write(2) of a static buffer to standard error
    let _ = unsafe { libc::write(2, MESSAGE.as_ptr().cast(), MESSAGE.len()) };
    signal_hook::low_level::exit(128 + sig);
}

/// Removes a temporary file or folder. The command's own thread may still be writing into a
/// folder while it is removed (a file made after `remove_dir_all` listed the folder makes it
/// fail as not empty), so a folder is removed again until it is gone; a file made in it after
/// that has no folder to go to.
fn remove(p: &Path) {
    if !p.is_dir() {
        let _ = std::fs::remove_file(p);
        return;
    }
    for _ in 0..200 {
        if std::fs::remove_dir_all(p).is_ok() || !p.exists() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// The thread that waits for SIGINT, SIGTERM or SIGHUP, removes every registered path and
/// exits; it replaces the plain handlers once it listens.
fn start_remover() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return; // the plain handlers stay: a signal still exits with 128 + its number
    };
    std::thread::spawn(move || {
        if let Some(sig) = signals.forever().next() {
            // held until the exit below: the main thread's `settle` waits for it
            let _exiting = EXITING.lock();
            let paths = PATHS.lock().map(|p| p.clone()).unwrap_or_default();
            for p in &paths {
                remove(p);
            }
            crate::console::note!(
                "interrupted: {} temporary file(s) removed; no result was replaced",
                paths.len()
            );
            std::process::exit(128 + sig);
        }
    });
    if let Ok(mut early) = EARLY.lock() {
        for id in early.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

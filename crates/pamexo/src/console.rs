//! Writes to the console that never end a program: a closed pipe, a full disk or a hung-up
//! terminal makes a write fail, and Rust's `print!` family then panics. Notes and progress go to
//! stderr through [`note!`] and are dropped when stderr cannot take them; a command whose
//! result is its standard output (`preset show`, `plan`) writes it with [`stdout`], which
//! returns the failure as an exit with a clear message.

use crate::Failure;
use std::io::Write;

/// A line on stderr, written whole in one call (stderr is unbuffered: `writeln!` would make a
/// system call per piece, and lines of two threads could interleave); a failed write is
/// ignored (the logs on disk hold everything).
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let mut line = format!($($arg)*);
        line.push('\n');
        let _ = std::io::stderr().write_all(line.as_bytes());
    }};
}
pub(crate) use note;

/// Writes `text` to stdout and flushes it; a failure is a run failure (exit 1) that says so.
pub fn stdout(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| Failure::run(format!("cannot write to standard output: {e}")))
}

/// Writes `text` to stdout when it can; a session's summary is already on disk, so a closed
/// console must not turn a finished session into a failure.
pub fn stdout_best_effort(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}

//! The therapist's side of pamexo: what a session leaves for people to read, and the console.
//!
//! - [`records`]: a session's summary (`summary.json`, `summary.md`), its events in words, the
//!   files of its folder, and a plan as JSON;
//! - [`plan_page`] and [`session_page`]: the plan's page (the best plan simulated against the
//!   patient's limits) and a session's report (its recorded trace and events);
//! - [`server`]: `pamexo serve`, a local web server to plan, run, watch, stop and review
//!   sessions, with its store, its security checks, its JSON API, its live socket and the
//!   sessions it runs; [`server::import`] indexes session folders written elsewhere.
//!
//! The command-line program (`crates/pamexo`) parses the arguments and calls these; nothing
//! here reads the command line.

pub mod plan_page;
pub mod records;
pub mod server;
pub mod session_page;

use pamexo_report::trace::{Decor, Trace};
use std::io::Write as _;
use std::path::Path;

/// Why the console or a page could not do what was asked: bad input (a file, a value, a
/// folder; the message names it) or a failed run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error {
    bad_input: bool,
    /// What went wrong, naming the file, key or value.
    pub message: String,
}

impl Error {
    /// Bad input.
    pub fn input(message: impl std::fmt::Display) -> Self {
        Error {
            bad_input: true,
            message: message.to_string(),
        }
    }

    /// A failed run.
    pub fn run(message: impl std::fmt::Display) -> Self {
        Error {
            bad_input: false,
            message: message.to_string(),
        }
    }

    /// Whether the input was at fault (the command line's exit code 2) rather than the run.
    pub fn is_input(&self) -> bool {
        self.bad_input
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Error {}

impl From<pamexo_hil::attach::AttachError> for Error {
    fn from(e: pamexo_hil::attach::AttachError) -> Self {
        match e {
            pamexo_hil::attach::AttachError::Input(m) => Error::input(m),
            pamexo_hil::attach::AttachError::Run(m) => Error::run(m),
        }
    }
}

/// A line on stderr, written whole in one call (stderr is unbuffered: `writeln!` would make a
/// system call per piece, and lines of two threads could interleave); a failed write is
/// ignored (the logs on disk hold everything).
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let mut line = format!($($arg)*);
        line.push('\n');
        let _ = std::io::stderr().write_all(line.as_bytes());
    }};
}

/// Writes `bytes` to `path` through a temporary file beside it, renamed into place: a failed
/// write (a full disk) leaves no partial file, and whatever was at `path` before stays.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let fail = |e: std::io::Error| Error::run(format!("{}: cannot write: {e}", path.display()));
    let mut tmp = tempfile::Builder::new()
        .prefix(".pamexo-")
        .tempfile_in(dir)
        .map_err(fail)?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .map_err(fail)?;
    tmp.persist(path).map_err(|e| fail(e.error))?;
    Ok(())
}

/// A simulated run's columns as a trace to draw, labelled `label`.
pub fn trace_of(label: String, columns: Vec<pamexo_sim::Column>) -> Trace {
    let (names, columns) = columns.into_iter().map(|c| (c.name, c.values)).unzip();
    Trace {
        label,
        names,
        columns,
    }
}

/// What a patient's profile draws on a trace's figures: the permitted range of motion per DOF
/// (degrees), the torque limit and the pressure limit.
pub fn patient_decor(p: &pamexo_therapy::Profile) -> Decor {
    Decor {
        ranges: ["fe", "ru"]
            .iter()
            .zip(p.range)
            .map(|(d, (lo, hi))| (d.to_string(), lo.to_degrees(), hi.to_degrees()))
            .collect(),
        torque_limit: Some(p.torque_limit),
        pressure_limit: Some(p.max_pressure / 1e5),
        ..Decor::default()
    }
}

/// A recorded trace (a session's `trace.csv`) to draw.
pub fn load_trace(path: &Path) -> Result<Trace, Error> {
    let (names, columns) = pamexo_sweep::read::read_trace(path).map_err(Error::input)?;
    Ok(Trace {
        label: path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into(),
        ),
        names,
        columns,
    })
}

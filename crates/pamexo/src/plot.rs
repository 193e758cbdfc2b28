//! `pamexo plot`: the figures and the moving wrist of any trace pamexo writes (`simulate`,
//! `session`, an FMU run; CSV or Parquet), optionally compared with a second trace.

use crate::Failure;
use pamexo_report::page::{escape, write_trace_dir};
use pamexo_report::trace::{Decor, Trace};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `pamexo plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Trace files (CSV or Parquet) that pamexo wrote: `simulate --out`, a session's
    /// `trace.csv`, an FMU's output with pamexo's column names.
    #[arg(required = true)]
    pub traces: Vec<PathBuf>,
    /// Output directory: each figure as SVG and PNG and a self-contained `index.html`; with
    /// several traces, one folder per trace and an `index.html` linking them.
    #[arg(long)]
    pub out: PathBuf,
    /// A second trace drawn over each (thin lines, "B"), with the differences A − B.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Replace the figures of an earlier `pamexo plot` in the output directory.
    #[arg(long)]
    pub force: bool,
}

/// Reads the trace at `path`, labelled by its file name.
pub fn load(path: &Path) -> Result<Trace, Failure> {
    Ok(pamexo_console::load_trace(path)?)
}

/// A short table of the trace: its span and the extremes of its angles, pressures and torques.
pub fn intro(trace: &Trace) -> String {
    let mut html = String::from("<table class=\"summary\">\n");
    if let Ok(t) = trace.time() {
        let _ = writeln!(
            html,
            "<tr><th>time</th><td>{:.3} to {:.3} s, {} rows</td></tr>",
            t[0],
            t[t.len() - 1],
            t.len()
        );
    }
    let extremes = |name: &str| {
        let v = trace.column(name)?;
        let (lo, hi) = v
            .iter()
            .filter(|x| x.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        lo.is_finite().then_some((lo, hi))
    };
    let rows = trace
        .dofs()
        .iter()
        .flat_map(|d| {
            [
                (format!("theta_{d}_deg"), format!("{d} angle"), "deg"),
                (format!("torque_{d}_n_m"), format!("{d} torque"), "N·m"),
            ]
        })
        .chain(
            trace
                .muscles()
                .iter()
                .map(|m| (format!("p_{m}_bar_abs"), format!("{m} pressure"), "bar abs")),
        )
        .collect::<Vec<_>>();
    for (column, what, unit) in rows {
        if let Some((lo, hi)) = extremes(&column) {
            let _ = writeln!(
                html,
                "<tr><th>{}</th><td>{lo:.3} to {hi:.3} {unit}</td></tr>",
                escape(&what)
            );
        }
    }
    html.push_str("</table>\n");
    html
}

/// Writes the figures of `trace` (compared with `other`) into `dir`, with `decor`.
pub fn write_dir(
    dir: &Path,
    trace: &Trace,
    other: Option<&Trace>,
    decor: &Decor,
) -> std::io::Result<()> {
    let title = match other {
        Some(o) => format!("{} (A) and {} (B)", trace.label, o.label),
        None => trace.label.clone(),
    };
    write_trace_dir(dir, &title, &intro(trace), trace, other, decor)
        .map(|_| ())
        .map_err(std::io::Error::other)
}

/// Runs the command.
pub fn run(args: &Args) -> Result<(), Failure> {
    let traces = args
        .traces
        .iter()
        .map(|p| load(p))
        .collect::<Result<Vec<_>, _>>()?;
    let other = args.compare.as_deref().map(load).transpose()?;
    let stems = folder_names(&args.traces)?;
    crate::output::stage_dir(&args.out, args.force, |tmp| {
        if let [only] = traces.as_slice() {
            return write_dir(tmp, only, other.as_ref(), &Decor::default());
        }
        let mut index = String::from(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>pamexo traces</title></head><body><h1>Traces</h1><ul>\n",
        );
        for (t, stem) in traces.iter().zip(&stems) {
            write_dir(&tmp.join(stem), t, other.as_ref(), &Decor::default())?;
            let _ = writeln!(
                index,
                "<li><a href=\"{0}/index.html\">{1}</a></li>",
                escape(stem),
                escape(&t.label)
            );
        }
        index.push_str("</ul></body></html>\n");
        std::fs::write(tmp.join("index.html"), index)
    })?;
    crate::console::note!(
        "{} trace(s) plotted into {} (open index.html)",
        traces.len(),
        args.out.display()
    );
    Ok(())
}

/// One folder name per trace, from its file stem; two traces with the same stem are refused.
fn folder_names(paths: &[PathBuf]) -> Result<Vec<String>, Failure> {
    let mut names: Vec<String> = Vec::new();
    for p in paths {
        let stem = p
            .file_stem()
            .map_or_else(|| "trace".into(), |s| s.to_string_lossy().to_string());
        if paths.len() > 1 && (names.contains(&stem) || stem == "index") {
            return Err(Failure::input(format!(
                "{}: a second trace named {stem:?}; with several traces each needs its own file name (one folder each)",
                p.display()
            )));
        }
        names.push(stem);
    }
    Ok(names)
}

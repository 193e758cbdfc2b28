//! `pamexo sweep`: a sweep file -> one table row per point (Parquet or CSV), on every core.

use crate::output::Outputs;
use crate::Failure;
use indicatif::{ProgressBar, ProgressStyle};
use pamexo_sweep::{Format, RunOptions, Sweep};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Arguments of `pamexo sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The sweep file (TOML; docs/sweeps.md).
    pub sweep: PathBuf,
    /// Where to write the table: `.parquet` or `.csv`.
    #[arg(long)]
    pub out: PathBuf,
    /// Worker threads (default: every core). The table is the same on any count.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also write a report into this directory: a histogram of each metric, a scatter of
    /// each metric against each key, the keys ranked by influence (Spearman's ρ; Sobol indices
    /// on a full grid) as figures, `influence.csv` and `index.html`.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Replace the output file (and the report's files) if they exist.
    #[arg(long)]
    pub force: bool,
}

/// Runs the command. SIGINT or SIGTERM stop it after the points under way; the finished rows
/// are written (a valid file) and the exit code is 128 + the signal.
pub fn run(args: &Args) -> Result<(), Failure> {
    let format = Format::from_path(&args.out).map_err(Failure::input)?;
    Outputs::check_targets(&[("--out", args.out.as_path())], args.force)?;
    if let Some(dir) = &args.report {
        crate::output::check_dir_target(dir, args.force)?;
    }
    if args.threads == Some(0) {
        return Err(Failure::input("--threads 0: expected at least 1"));
    }
    let signal = Arc::new(AtomicUsize::new(0));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)
            .map_err(|e| Failure::run(format!("cannot install the signal handler: {e}")))?;
    }
    let loaded = Sweep::load_until(&args.sweep, &|| signal.load(Ordering::Relaxed) != 0);
    let sig = signal.load(Ordering::SeqCst);
    let sweep = match loaded {
        Err(e) if sig == 0 => return Err(Failure::input(e)),
        Ok(s) if sig == 0 => s,
        _ => {
            return Err(Failure::code(
                128 + sig.min(127) as u8,
                "interrupted while checking the sweep: nothing ran, nothing was written",
            ))
        }
    };
    let stop = AtomicBool::new(false);
    let total = sweep.points.len();
    let bar = if std::io::stderr().is_terminal() {
        let pb = ProgressBar::new(total as u64);
        pb.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {per_sec}, eta {eta}")
                .expect("a valid template"),
        );
        Some(pb)
    } else {
        None
    };
    let progress = |n: usize| {
        if signal.load(Ordering::Relaxed) != 0 {
            stop.store(true, Ordering::Relaxed);
        }
        if let Some(pb) = &bar {
            pb.set_position(n as u64);
        }
    };
    let started = Instant::now();
    let table = sweep
        .run(&RunOptions {
            threads: args.threads,
            stop: Some(&stop),
            progress: Some(&progress),
        })
        .map_err(Failure::run)?;
    if let Some(pb) = &bar {
        pb.finish_and_clear();
    }
    let elapsed = started.elapsed().as_secs_f64();
    let mut outputs = Outputs::default();
    outputs.stage(&args.out, |w| table.write(format, w))?;
    outputs.commit()?;
    if let Some(dir) = &args.report {
        let grid = sweep.design.kind == pamexo_sweep::Kind::Grid && table.rows.len() == total;
        let title = format!("Sweep {}", args.sweep.display());
        crate::output::stage_dir(dir, args.force, |tmp| {
            pamexo_sweep::report::write_report(tmp, &title, &table, grid)
        })?;
        crate::console::note!("the sweep's report in {} (open index.html)", dir.display());
    }
    let failed = table.rows.iter().filter(|r| r.status != "ok").count();
    crate::console::note!(
        "{}: {} of {} runs to {} in {:.2} s ({:.0} runs/s){}",
        args.sweep.display(),
        table.rows.len(),
        total,
        args.out.display(),
        elapsed,
        table.rows.len() as f64 / elapsed.max(1e-9),
        if failed > 0 {
            format!("; {failed} failed (see the status column)")
        } else {
            String::new()
        }
    );
    let sig = signal.load(Ordering::SeqCst);
    if sig != 0 {
        return Err(Failure::code(
            128 + sig.min(127) as u8,
            format!(
                "interrupted: the {} finished runs are in {}",
                table.rows.len(),
                args.out.display()
            ),
        ));
    }
    Ok(())
}

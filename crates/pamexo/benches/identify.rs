//! `cargo bench --bench identify`: the Sarosi fit of the shipped DMSP-10-250 map with 10 starts,
//! timed for pamexo beside SciPy's `least_squares(method="lm")` from the same start points with
//! the same residuals, analytic Jacobian and tolerances (`benches/baselines/scipy_fit.py`), run
//! from this same command. Prints the time ratio and both final costs. Needs `pip install scipy`.
//!
//! Then a large map: the shipped map's rows repeated to 1,000,000 (100,000 with
//! `PAMEXO_BENCH_QUICK`) with a deterministic ±0.5 N jitter on the force, read from CSV text and
//! fitted (Sarosi, 10 starts): the time of each, once (a fit of six parameters is linear in the
//! rows).

use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
use pamexo_ident::fit::start_points;
use pamexo_ident::{fit, FitOptions, Law};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The large map of the module docs: its CSV text.
fn large_map_text(map: &ForceMap, rows: usize) -> String {
    let mut text = String::with_capacity(rows * 24);
    text.push_str("pressure_kpa,contraction,force_n\n");
    for i in 0..rows {
        let p = &map.points[i % map.points.len()];
        // a fixed, well-spread jitter in [-0.5, 0.5] N (golden-ratio sequence)
        let jitter =
            ((i as f64 * 0.618_033_988_749_895).fract() - 0.5) * (p.force > 1.0) as u8 as f64;
        let _ = writeln!(
            text,
            "{},{},{:.4}",
            p.pressure / 1e3,
            p.contraction,
            p.force + jitter
        );
    }
    text
}

/// Reads and fits the large map; prints both times.
fn large_map(map: &ForceMap, quick: bool) {
    let rows = if quick { 100_000 } else { 1_000_000 };
    let text = large_map_text(map, rows);
    let t0 = Instant::now();
    let large = ForceMap::parse(&text, "large.csv", None).unwrap();
    let read = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let r = fit(&large, Law::Sarosi, &FitOptions::default()).unwrap();
    let fitted = t1.elapsed().as_secs_f64();
    println!(
        "large map: {} rows ({:.1} MB of CSV): read {read:.2} s, Sarosi fit {fitted:.2} s ({} starts, RMSE {:.3} N)",
        large.points.len(),
        text.len() as f64 / 1e6,
        r.starts,
        r.rmse
    );
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let map = ForceMap::parse(BUILTIN_CSV, "dmsp-10-250", None).unwrap();
    let options = FitOptions::default();
    let mut samples = Vec::new();
    let started = Instant::now();
    let mut result = None;
    while samples.len() < 5
        || (started.elapsed().as_secs_f64() < if quick { 0.2 } else { 2.0 } && samples.len() < 1000)
    {
        let t0 = Instant::now();
        result = Some(fit(&map, Law::Sarosi, &options).unwrap());
        samples.push(t0.elapsed().as_secs_f64());
    }
    samples.sort_by(f64::total_cmp);
    let ours = samples[samples.len() / 2];
    let result = result.unwrap();
    println!(
        "identification benchmark: Sarosi, DMSP-10-250 map ({} points), {} starts, tolerances {:e}",
        map.points.len(),
        options.starts,
        options.lm.ftol
    );
    println!("pamexo LM          {:>10.3} ms   best cost {:.9} N²   starts at best {}/{}   ({} residual evaluations)", ours * 1e3, result.cost, result.starts_at_best, result.starts, result.evaluations);
    large_map(&map, quick);

    let mut problem = String::new();
    writeln!(
        problem,
        "tol {:e} {:e} {:e}",
        options.lm.ftol, options.lm.xtol, options.lm.gtol
    )
    .unwrap();
    writeln!(problem, "reps {}", if quick { 1 } else { 5 }).unwrap();
    for p in &map.points {
        writeln!(
            problem,
            "point {:e} {:e} {:e}",
            p.pressure / 1e5,
            100.0 * p.contraction,
            p.force
        )
        .unwrap();
    }
    for s in start_points(&map, Law::Sarosi, &options) {
        let v: Vec<String> = s.iter().map(|x| format!("{x:e}")).collect();
        writeln!(problem, "start {}", v.join(" ")).unwrap();
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("identify-bench");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("sarosi-dmsp.txt");
    std::fs::write(&file, problem).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/baselines/scipy_fit.py");
    let out = Command::new("python3")
        .env("OPENBLAS_NUM_THREADS", "1")
        .arg(&script)
        .arg(&file)
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let w: Vec<&str> = text.split_whitespace().collect();
            let get = |k: &str| {
                w.iter()
                    .position(|x| *x == k)
                    .and_then(|i| w.get(i + 1))
                    .and_then(|v| v.parse::<f64>().ok())
            };
            let (Some(t), Some(cost)) = (get("median_seconds"), get("best_cost")) else {
                println!("SciPy baseline printed no result: {text}");
                return;
            };
            println!(
                "SciPy least_squares{:>10.3} ms   best cost {:.9} N²   ({} residual evaluations)",
                t * 1e3,
                cost,
                get("nfev").unwrap_or(f64::NAN)
            );
            let rel = (result.cost - cost) / cost;
            let verdict = if rel.abs() <= 1e-9 {
                "equal to SciPy's within 1e-9 relative"
            } else if rel < 0.0 {
                "lower than SciPy's"
            } else {
                "HIGHER than SciPy's"
            };
            println!(
                "ratio SciPy / pamexo: {:.1}; pamexo's final cost is {verdict} ({rel:+.3e} relative)",
                t / ours
            );
        }
        Ok(o) => println!(
            "SciPy baseline skipped: {}",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ),
        Err(e) => println!("SciPy baseline skipped: python3: {e}"),
    }
}

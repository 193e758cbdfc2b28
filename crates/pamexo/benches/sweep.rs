//! `cargo bench --bench sweep`: sweep throughput, mode-1 scenarios per second with metrics only,
//! for pamexo's sweep runner on 1 and 2 threads, beside two outside baselines run in the same
//! command, interleaved round after round:
//! - the command-line program called once per scenario (`pamexo simulate <file> --no-trace
//!   --summary s.json`: what a script that shells out pays);
//! - SciPy's `solve_ivp` (LSODA) on the same equations and parameters, one Python process
//!   looping over the points (`benches/baselines/scipy_wrist.py --sweep`).
//!
//! The design is a seeded Latin hypercube over the wrist preset (`wrist-paper`, 6.06 s each):
//! the patient's wrist stiffness and damping, the bearing damping and the force-law scale, with
//! the standard metrics (per DOF range, extremes, final angle and peak torque; per muscle the
//! peak pressure). The baselines run a subset of the points (they are slower) and are quoted
//! as runs per second. The reached ranges of SciPy and pamexo are compared as a check that both
//! ran the same scenarios. Also measured: the Python package's overhead per `simulate` call
//! beyond the Rust solve (needs `PAMEXO_PYTHON` naming a Python with pamexo installed).
//!
//! Last, a whole process: `pamexo simulate wrist-paper --out t.csv` against the C/CVODE
//! reference program on the same scenario writing its solution file, alternated, medians.
//!
//! `PAMEXO_BENCH_QUICK=1` shortens it; `PAMEXO_PYTHON` names the Python (default `python3`).

#[path = "baselines/params.rs"]
mod baseline_params;

use baseline_params::{build_cvode, median_spread, params, scipy_available, time_process};
use pamexo_scenario::{presets, set_value};
use pamexo_sweep::design::{Design, DesignSpec, DistributionName, Kind, ParameterSpec};
use pamexo_sweep::{RunOptions, Runner};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const BASE: &str = "wrist-paper";

fn design(samples: u64) -> Design {
    let p = |key: &str, distribution, low, high| ParameterSpec {
        key: key.into(),
        values: None,
        distribution: Some(distribution),
        low: Some(low),
        high: Some(high),
        mean: None,
        sd: None,
    };
    Design::from_spec(&DesignSpec {
        kind: Kind::Lhs,
        samples: Some(samples),
        seed: 1,
        parameters: vec![
            p(
                "joints.fe.wrist_stiffness_n_m_per_rad",
                DistributionName::LogUniform,
                0.1,
                5.0,
            ),
            p(
                "joints.fe.wrist_damping_n_m_s_per_rad",
                DistributionName::Uniform,
                0.0,
                0.2,
            ),
            p(
                "joints.fe.bearing_damping_n_m_s_per_rad",
                DistributionName::Uniform,
                1.0,
                4.0,
            ),
            p("muscle.force_scale", DistributionName::Uniform, 0.2, 0.32),
        ],
    })
    .expect("a valid design")
}

/// The text of one point's scenario.
fn point_text(keys: &[String], point: &[f64]) -> String {
    let mut text = presets::text(BASE).expect("preset");
    for (k, v) in keys.iter().zip(point) {
        text = set_value(&text, k, *v, None).expect("a settable key");
    }
    text
}

/// Runs per second of the command-line program, once per point.
fn cli_rate(dir: &Path, files: &[PathBuf]) -> f64 {
    let exe = env!("CARGO_BIN_EXE_pamexo");
    let summary = dir.join("s.json");
    let t0 = Instant::now();
    for f in files {
        let out = Command::new(exe)
            .arg("simulate")
            .arg(f)
            .args(["--no-trace", "--force", "--summary"])
            .arg(&summary)
            .output()
            .expect("pamexo runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    files.len() as f64 / t0.elapsed().as_secs_f64()
}

/// Runs per second of SciPy, and its reached ranges (degrees).
fn scipy_rate(python: &str, files: &[PathBuf]) -> Result<(f64, Vec<f64>), String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/baselines/scipy_wrist.py");
    let out = Command::new(python)
        .env("OPENBLAS_NUM_THREADS", "1")
        .arg(script)
        .arg("--sweep")
        .args(files)
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).to_string());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let words: Vec<&str> = text.split_whitespace().collect();
    let total: f64 = words[1].parse().map_err(|_| "no total".to_string())?;
    let ranges = words[5..].iter().filter_map(|w| w.parse().ok()).collect();
    Ok((files.len() as f64 / total, ranges))
}

/// The Python package's overhead per simulate call beyond the Rust solve, µs (median of the
/// script's repetitions), or why it was not measured.
fn python_overhead(python: &str) -> Result<String, String> {
    let code = r#"
import time, statistics, pamexo
s = pamexo.Scenario.preset("wrist-paper-ta0.3")
cols = ["theta_fe_deg"]
for _ in range(20): pamexo.simulate(s, columns=cols)
over, total = [], []
for _ in range(300):
    t0 = time.perf_counter(); r = pamexo.simulate(s, columns=cols); dt = time.perf_counter() - t0
    over.append(dt - r.solve_seconds); total.append(dt)
print(f"overhead_us {statistics.median(over)*1e6:.1f} p90_us {sorted(over)[int(0.9*len(over))]*1e6:.1f} total_us {statistics.median(total)*1e6:.1f}")
"#;
    let out = Command::new(python)
        .args(["-c", code])
        .output()
        .map_err(|e| e.to_string())?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
    } else {
        Err(String::from_utf8_lossy(&out.stderr)
            .lines()
            .last()
            .unwrap_or("")
            .to_string())
    }
}

/// Times whole processes, alternated: pamexo simulate with its CSV trace, and the CVODE
/// program on the same scenario (its rtol and tolerances) writing its solution.
fn whole_process(dir: &Path, cvode: &Path, n: usize) {
    let (scenario, _) = pamexo_scenario::load(BASE).expect("preset");
    let p = dir.join("whole.txt");
    std::fs::write(&p, params(&scenario.simulation, &scenario.solver, 1)).unwrap();
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for _ in 0..n {
        ours.push(time_process(
            Command::new(env!("CARGO_BIN_EXE_pamexo"))
                .args(["simulate", BASE, "--force", "--out"])
                .arg(dir.join("whole.csv")),
        ));
        theirs.push(time_process(
            Command::new(cvode).arg(&p).arg(dir.join("whole-cvode.txt")),
        ));
    }
    let (a, alo, ahi) = median_spread(&ours);
    let (b, blo, bhi) = median_spread(&theirs);
    let rows = std::fs::read_to_string(dir.join("whole.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    println!(
        "whole process, {n} alternated runs: pamexo simulate {BASE} --out t.csv ({rows} rows x 33 columns) median {:.2} ms ({:.2} .. {:.2}); CVODE program (8 state columns) {:.2} ms ({:.2} .. {:.2}); ratio {:.2}",
        a * 1e3, alo * 1e3, ahi * 1e3, b * 1e3, blo * 1e3, bhi * 1e3, a / b
    );
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let (n, n_cli, n_scipy, rounds) = if quick {
        (600, 40, 6, 2)
    } else {
        (3000, 100, 12, 5)
    };
    let python = std::env::var("PAMEXO_PYTHON").unwrap_or_else(|_| "python3".into());
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sweep-bench");
    std::fs::create_dir_all(&dir).unwrap();

    let d = design(n);
    let points = d.points();
    let keys = d.keys();
    let base = pamexo_scenario::load(BASE).expect("preset").0.spec;
    let runner = Runner::new(base, BASE, keys.clone(), None).expect("runner");
    runner.check(&points).expect("points");
    let cli_files: Vec<PathBuf> = (0..n_cli)
        .map(|i| {
            let f = dir.join(format!("point-{i}.toml"));
            std::fs::write(&f, point_text(&keys, &points.point(i))).unwrap();
            f
        })
        .collect();
    let scipy = scipy_available(&python);
    let scipy_files: Vec<PathBuf> = (0..n_scipy)
        .map(|i| {
            let s = pamexo_scenario::parse(&point_text(&keys, &points.point(i)), "point").unwrap();
            let f = dir.join(format!("scipy-{i}.txt"));
            std::fs::write(&f, params(&s.simulation, &s.solver, 1)).unwrap();
            f
        })
        .collect();

    println!("sweep throughput: {n} mode-1 points ({BASE}, LHS over 4 keys, standard metrics, no trace), {rounds} interleaved rounds; CLI on {n_cli} points, SciPy on {n_scipy}");
    let (mut one, mut two, mut cli, mut sci) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut check = None;
    for round in 0..rounds {
        for j in 0..4 {
            match (j + round) % 4 {
                k @ (0 | 1) => {
                    let threads = k + 1;
                    let t0 = Instant::now();
                    let table = runner
                        .run(
                            &points,
                            0,
                            &RunOptions {
                                threads: Some(threads),
                                ..RunOptions::default()
                            },
                        )
                        .unwrap();
                    let rate = n as f64 / t0.elapsed().as_secs_f64();
                    assert!(table.rows.iter().all(|r| r.status == "ok"));
                    if threads == 1 {
                        one.push(rate)
                    } else {
                        two.push(rate)
                    }
                    check.get_or_insert(table);
                }
                2 => cli.push(cli_rate(&dir, &cli_files)),
                _ => match &scipy {
                    Ok(()) => match scipy_rate(&python, &scipy_files) {
                        Ok((rate, ranges)) => {
                            sci.push(rate);
                            let table = check.as_ref();
                            if let (Some(t), 0) = (table, round) {
                                let worst = ranges
                                    .iter()
                                    .zip(&t.rows)
                                    .map(|(r, row)| (r - row.metrics[0]).abs())
                                    .fold(0.0, f64::max);
                                println!("check: SciPy's reached ranges differ from pamexo's by at most {worst:.2e} deg over its {} points", ranges.len());
                            }
                        }
                        Err(e) => println!("SciPy failed: {e}"),
                    },
                    Err(e) if round == 0 => println!("SciPy baseline skipped: {e}"),
                    Err(_) => {}
                },
            }
        }
    }
    let row = |name: &str, v: &[f64], reference: f64| {
        if v.is_empty() {
            return;
        }
        let (m, lo, hi) = median_spread(v);
        println!(
            "| {name} | {m:.0} | {lo:.0} .. {hi:.0} | {:.1} |",
            reference / m
        );
    };
    let (m2, _, _) = median_spread(&two);
    println!("| runner | runs/s (median) | spread (rounds) | pamexo 2 threads / this |");
    println!("|---|---|---|---|");
    row("pamexo sweep, 2 threads", &two, m2);
    row("pamexo sweep, 1 thread", &one, m2);
    row("pamexo simulate per scenario (CLI)", &cli, m2);
    row("SciPy solve_ivp LSODA loop (1 process)", &sci, m2);
    let speedups: Vec<f64> = one.iter().zip(&two).map(|(a, b)| b / a).collect();
    let (s, lo, hi) = median_spread(&speedups);
    println!("speed-up 1 -> 2 threads (same round): median {s:.2} ({lo:.2} .. {hi:.2})");
    match build_cvode(&dir) {
        Ok(exe) => whole_process(&dir, &exe, if quick { 15 } else { 41 }),
        Err(e) => println!("whole-process comparison skipped: {e}"),
    }
    match python_overhead(&python) {
        Ok(line) => println!("Python simulate overhead beyond the Rust solve: {line}"),
        Err(e) => println!("Python overhead not measured (pamexo not importable by {python}): {e}"),
    }
}

//! `cargo bench --bench engine`: a work-precision benchmark. Mode 1 (t_a = 1.5 s), mode 2 at
//! 0.5, 5 and 15 Hz, and the stiff case (mode 2 at 0.5 Hz on the exact flow law), each at rtol
//! 1e-4 to 1e-10, for pamexo (DOPRI5 and `auto`) beside two outside baselines of the same
//! equations and parameters run from this same command: SUNDIALS CVODE (BDF, C,
//! `benches/baselines/cvode_wrist.c`) and SciPy `solve_ivp` (LSODA,
//! `benches/baselines/scipy_wrist.py`). pamexo DOPRI5 also runs at rtol 1e-2, 1e-3, 1e-11 and
//! 1e-12 so that every baseline's error falls inside its work-precision curve. Each run's error
//! is measured against a tight-tolerance pamexo solution (rtol 1e-13), cross-checked against
//! CVODE at rtol 1e-12.
//!
//! The solvers run interleaved, round after round (the order rotates each round), so a load
//! change on the machine hits all of them; each is timed in every round and the table gives
//! the median over rounds and the spread (lowest to highest round). Speed is compared at equal
//! *accuracy*: pamexo DOPRI5's time at a baseline's angle error, interpolated log-log between
//! its own rtol points.
//!
//! Needs `gcc`, Debian's `libsundials-dev` and `pip install scipy`; a missing baseline is
//! reported and skipped. `PAMEXO_BENCH_QUICK=1` shortens the repetitions; `PAMEXO_PYTHON`
//! names the Python with SciPy (default `python3`).

#[path = "baselines/params.rs"]
mod baseline_params;

use baseline_params::{build_cvode, median_spread, params, scipy_available, time_process};
use pamexo_model::Model;
use pamexo_scenario::Scenario;
use pamexo_sim::{simulate, Method, Simulation, SolverOptions, Trace};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// (label, preset, exact flow law).
const CASES: &[(&str, &str, bool)] = &[
    ("mode 1, t_a = 1.5 s", "wrist-paper", false),
    ("mode 2, 0.5 Hz", "wrist-paper-mode2-0.5hz", false),
    ("mode 2, 5 Hz", "wrist-paper-mode2-5hz", false),
    ("mode 2, 15 Hz", "wrist-paper-mode2-15hz", false),
    ("mode 2, 0.5 Hz, exact law", "wrist-paper-mode2-0.5hz", true),
];

/// The tolerances of the table (every solver).
const RTOLS: [f64; 4] = [1e-4, 1e-6, 1e-8, 1e-10];
/// pamexo DOPRI5's tolerances: the table's and more on either side, so that the speed at equal
/// accuracy is interpolated rather than bounded.
const OUR_RTOLS: [f64; 8] = [1e-2, 1e-3, 1e-4, 1e-6, 1e-8, 1e-10, 1e-11, 1e-12];
/// The reference solution's tolerance.
const REFERENCE_RTOL: f64 = 1e-13;

/// Tolerances scaled with rtol: angles 1e-2 rtol rad, rates rtol rad/s, pressures rtol bar.
fn options(rtol: f64) -> SolverOptions {
    options_with(rtol, Method::Dopri5)
}

fn options_with(rtol: f64, method: Method) -> SolverOptions {
    SolverOptions {
        method,
        rtol,
        atol_angle: 1e-2 * rtol,
        atol_rate: rtol,
        atol_pressure: 1e5 * rtol,
        // the exact law at the tightest tolerances needs more steps than a scenario's default
        max_steps: 100_000_000,
        ..SolverOptions::default()
    }
}

/// Largest angle error (deg) and pressure error (bar) of `rows` against the reference.
fn errors(model: &Model, reference: &Trace, rows: &[Vec<f64>]) -> (f64, f64) {
    let (mut ea, mut ep): (f64, f64) = (0.0, 0.0);
    assert_eq!(rows.len(), reference.len(), "solution rows");
    for (r, row) in rows.iter().enumerate() {
        let y = reference.state(r);
        for k in 0..model.dofs() {
            let i = model.angle_index(k);
            ea = ea.max((row[i] - y[i]).abs().to_degrees());
        }
        for i in 0..model.muscle_count() {
            let j = model.pressure_index(i);
            ep = ep.max((row[j] - y[j]).abs() / 1e5);
        }
    }
    (ea, ep)
}

struct Timing {
    seconds: f64,
    steps: String,
    rhs: String,
    error: (f64, f64),
}

fn time_pamexo(sim: &Simulation, o: &SolverOptions, reference: &Trace, budget: f64) -> Timing {
    let mut samples = Vec::new();
    let started = Instant::now();
    let mut last = None;
    while samples.len() < 3 || (started.elapsed().as_secs_f64() < budget && samples.len() < 2000) {
        let t0 = Instant::now();
        let trace = simulate(sim, o).expect("pamexo run");
        samples.push(t0.elapsed().as_secs_f64());
        last = Some(trace);
    }
    samples.sort_by(f64::total_cmp);
    let trace = last.unwrap();
    let rows: Vec<Vec<f64>> = (0..trace.len()).map(|r| trace.state(r).to_vec()).collect();
    Timing {
        seconds: samples[samples.len() / 2],
        steps: trace.stats.accepted_steps.to_string(),
        rhs: trace.stats.rhs_evaluations.to_string(),
        error: errors(&sim.model, reference, &rows),
    }
}

fn run_baseline(
    cmd: &mut Command,
    out: &Path,
    model: &Model,
    reference: Option<&Trace>,
) -> Result<(Timing, Vec<Vec<f64>>), String> {
    let output = cmd.output().map_err(|e| format!("cannot start: {e}"))?;
    if !output.status.success() {
        return Err(String::from_utf8_lossy(&output.stderr).trim().to_string());
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let words: Vec<&str> = stdout.split_whitespace().collect();
    let get = |key: &str| {
        words
            .iter()
            .position(|w| *w == key)
            .and_then(|i| words.get(i + 1))
            .map(|s| s.to_string())
    };
    let seconds: f64 = get("median_seconds")
        .and_then(|s| s.parse().ok())
        .ok_or("no timing printed")?;
    let text = std::fs::read_to_string(out).map_err(|e| e.to_string())?;
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| {
            l.split_whitespace()
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let error = reference.map_or((f64::NAN, f64::NAN), |r| errors(model, r, &rows));
    Ok((
        Timing {
            seconds,
            steps: get("steps").unwrap_or_default(),
            rhs: get("rhs").unwrap_or_default(),
            error,
        },
        rows,
    ))
}

/// The scenario of a case: the preset, with the exact flow law when asked (a typed key).
fn case_scenario(preset: &str, exact: bool) -> Scenario {
    let (scenario, _) = pamexo_scenario::load(preset).expect("preset");
    if !exact {
        return scenario;
    }
    let spec = pamexo_scenario::keys::set(
        &scenario.spec,
        "valves.regularisation",
        toml::Value::String("off".into()),
    )
    .expect("key");
    pamexo_scenario::compile(spec, preset).expect("exact-law scenario")
}

/// One solver's results at one rtol: a timing per round.
struct Series {
    solver: &'static str,
    rtol: f64,
    rounds: Vec<Timing>,
}

impl Series {
    fn median(&self) -> f64 {
        let mut t: Vec<f64> = self.rounds.iter().map(|r| r.seconds).collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    }
    fn spread(&self) -> (f64, f64) {
        let t = self.rounds.iter().map(|r| r.seconds);
        (
            t.clone().fold(f64::INFINITY, f64::min),
            t.fold(0.0, f64::max),
        )
    }
}

/// pamexo DOPRI5's time at angle error `err`, interpolated log-log between its rtol points, as
/// (time, exact): beyond its least accurate point the time of that point (pamexo is then more
/// accurate for that time, so the ratio is a lower bound); `None` below its most accurate one.
fn time_at_error(points: &[(f64, f64)], err: f64) -> Option<(f64, bool)> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(e, t)| *e > 0.0 && *t > 0.0)
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (least_err, least_t) = *p.last()?;
    if err > least_err {
        return Some((least_t, false));
    }
    p.windows(2).find_map(|w| {
        let ((e0, t0), (e1, t1)) = (w[0], w[1]);
        (err >= e0 && err <= e1).then(|| {
            let f = (err.ln() - e0.ln()) / (e1.ln() - e0.ln()).max(1e-300);
            ((t0.ln() + f * (t1.ln() - t0.ln())).exp(), true)
        })
    })
}

/// Runs one baseline executable (or script) on a case at one rtol; `None` when it failed.
#[allow(clippy::too_many_arguments)]
fn baseline(
    dir: &Path,
    name: &str,
    preset: &str,
    sim: &Simulation,
    o: &SolverOptions,
    reps: usize,
    reference: &Trace,
    command: &mut Command,
) -> Option<Timing> {
    let p = dir.join(format!("{preset}-{name}-{:e}.txt", o.rtol));
    std::fs::write(&p, params(sim, o, reps)).unwrap();
    let out = dir.join(format!("{preset}-{name}-{:e}-out.txt", o.rtol));
    match run_baseline(command.arg(&p).arg(&out), &out, &sim.model, Some(reference)) {
        Ok((t, _)) => Some(t),
        Err(e) => {
            println!("  {name} at rtol {:e} failed: {e}", o.rtol);
            None
        }
    }
}

/// The one-DOF mode-1 run of the whole-process comparison: the preset with its flexion pair
/// alone (the paper's Fig. 17 run), written as a scenario file.
fn one_dof_text() -> String {
    let text = pamexo_scenario::presets::text("wrist-paper").expect("preset");
    let cut = |t: &str, from: &str, to: &str| {
        let (a, rest) = t.split_once(from).expect("section in the preset");
        let (_, b) = rest.split_once(to).expect("next section in the preset");
        format!("{a}{to}{b}")
    };
    let edits = [
        ("dofs = [\"fe\", \"ru\"]", "dofs = [\"fe\"]"),
        (
            "angles_deg = { fe = 0.0, ru = 0.0 }",
            "angles_deg = { fe = 0.0 }",
        ),
        ("active = [\"fe_ext\", \"ru_uln\"]", "active = [\"fe_ext\"]"),
    ];
    let mut t = cut(&text, "[joints.ru]", "[muscle]");
    for (from, to) in edits {
        assert!(t.contains(from), "the preset no longer holds {from}");
        t = t.replace(from, to);
    }
    t
}

/// One mode-1 run as a whole process, `n` times each, the two programs alternated: `pamexo
/// simulate FILE` (parse, compile, solve, metrics) against the CVODE program on the same
/// equations, parameters and tolerances (read its parameters, solve). Twice: writing nothing
/// (`--no-trace`; the C program's `-`), then each writing its trace (pamexo's CSV of every
/// column, the C program's state columns). Start-up, reading and writing count on both sides.
fn whole_process(dir: &Path, cvode: &Path, n: usize) {
    let file = dir.join("one-dof.toml");
    std::fs::write(&file, one_dof_text()).unwrap();
    let scenario = pamexo_scenario::load(file.to_str().unwrap())
        .expect("one-DOF scenario")
        .0;
    let p = dir.join("one-dof.txt");
    std::fs::write(&p, params(&scenario.simulation, &scenario.solver, 1)).unwrap();
    println!(
        "\n## whole process, one mode-1 run (one DOF, t_a = 1.5 s, the preset's solver and rtol {:e}), {n} runs each, alternated",
        scenario.solver.rtol
    );
    let (csv, txt) = (dir.join("one-dof.csv"), dir.join("one-dof-cvode.txt"));
    let pamexo = || {
        let mut c = Command::new(env!("CARGO_BIN_EXE_pamexo"));
        c.arg("simulate").arg(&file);
        c
    };
    for writes in [false, true] {
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let mut cmd = pamexo();
            if writes {
                cmd.arg("--force").arg("--out").arg(&csv);
            } else {
                cmd.arg("--no-trace");
            }
            ours.push(time_process(&mut cmd));
            let mut cmd = Command::new(cvode);
            cmd.arg(&p);
            if writes {
                cmd.arg(&txt);
            } else {
                cmd.arg("-");
            }
            theirs.push(time_process(&mut cmd));
        }
        let (a, alo, ahi) = median_spread(&ours);
        let (b, blo, bhi) = median_spread(&theirs);
        let what = if writes {
            "each writing its trace (pamexo: CSV, every column; C: state columns)"
        } else {
            "writing nothing (pamexo --no-trace; C: -)"
        };
        println!("{what}: pamexo median {:.2} ms ({:.2} .. {:.2}); CVODE program {:.2} ms ({:.2} .. {:.2}); ratio pamexo / CVODE {:.2}",
            a * 1e3, alo * 1e3, ahi * 1e3, b * 1e3, blo * 1e3, bhi * 1e3, a / b);
    }
    println!(
        "the two traces differ by at most {:.2e} deg in the angle",
        angle_difference(&csv, &txt)
    );
}

/// The largest difference, degrees, between pamexo's `theta_fe_deg` column and the C program's
/// first column (radians), row by row on the shared output grid.
fn angle_difference(csv: &Path, txt: &Path) -> f64 {
    let csv = std::fs::read_to_string(csv).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "theta_fe_deg").unwrap();
    let ours = lines.map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap());
    let c = std::fs::read_to_string(txt).unwrap();
    let theirs = c.lines().map(|l| {
        l.split_whitespace()
            .next()
            .unwrap()
            .parse::<f64>()
            .unwrap()
            .to_degrees()
    });
    ours.zip(theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let rounds = if quick { 2 } else { 5 };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("engine-bench");
    std::fs::create_dir_all(&dir).unwrap();
    let cvode = build_cvode(&dir);
    if let Ok(exe) = &cvode {
        whole_process(&dir, exe, if quick { 31 } else { 101 });
    }
    // `cargo bench --bench engine -- whole`: the whole-process comparison alone
    if std::env::args().skip(1).any(|a| a == "whole") {
        return;
    }
    let python = std::env::var("PAMEXO_PYTHON").unwrap_or_else(|_| "python3".into());
    let scipy = scipy_available(&python);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/baselines/scipy_wrist.py");
    println!("pamexo work-precision benchmark: one core per run, {rounds} interleaved rounds, median and spread over rounds; errors against a pamexo rtol = {REFERENCE_RTOL:e} reference");
    if let Err(e) = &cvode {
        println!("CVODE baseline skipped: {e}");
    }
    if let Err(e) = &scipy {
        println!("SciPy baseline skipped: {e}");
    }
    for (label, preset, exact) in CASES {
        let scenario = case_scenario(preset, *exact);
        let sim = &scenario.simulation;
        let reference = simulate(sim, &options(REFERENCE_RTOL)).expect("reference run");
        println!("\n## {label}");
        if let Ok(exe) = &cvode {
            if let Some(t) = baseline(
                &dir,
                "cvode-ref",
                preset,
                sim,
                &options(1e-12),
                1,
                &reference,
                &mut Command::new(exe),
            ) {
                println!("reference check: CVODE at 1e-12 differs from pamexo at {REFERENCE_RTOL:e} by {:.2e} deg, {:.2e} bar", t.error.0, t.error.1);
            }
        }
        let mut series: Vec<Series> = Vec::new();
        for rtol in OUR_RTOLS {
            for solver in [
                "pamexo dopri5",
                "pamexo auto",
                "CVODE BDF (C)",
                "SciPy LSODA",
            ] {
                if solver == "pamexo dopri5" || RTOLS.contains(&rtol) {
                    series.push(Series {
                        solver,
                        rtol,
                        rounds: Vec::new(),
                    });
                }
            }
        }
        for round in 0..rounds {
            for rtol in OUR_RTOLS {
                // the order of the solvers rotates with the round
                for j in 0..4 {
                    let k = (j + round) % 4;
                    let Some(s) = series.iter_mut().find(|s| {
                        s.rtol == rtol
                            && s.solver
                                == [
                                    "pamexo dopri5",
                                    "pamexo auto",
                                    "CVODE BDF (C)",
                                    "SciPy LSODA",
                                ][k]
                    }) else {
                        continue;
                    };
                    let timing = match k {
                        0 => Some(time_pamexo(
                            sim,
                            &options(rtol),
                            &reference,
                            if quick { 0.05 } else { 0.3 },
                        )),
                        1 => Some(time_pamexo(
                            sim,
                            &options_with(rtol, Method::Auto),
                            &reference,
                            if quick { 0.05 } else { 0.3 },
                        )),
                        2 => cvode.as_ref().ok().and_then(|exe| {
                            baseline(
                                &dir,
                                "cvode",
                                preset,
                                sim,
                                &options(rtol),
                                if quick { 3 } else { 11 },
                                &reference,
                                &mut Command::new(exe),
                            )
                        }),
                        _ => {
                            // SciPy is slow: one run per round, at most three rounds, not on
                            // the exact law (LSODA stalls on it) and not below rtol 1e-8
                            if scipy.is_err() || round >= 3 || *exact || rtol < 1e-8 {
                                None
                            } else {
                                baseline(
                                    &dir,
                                    "scipy",
                                    preset,
                                    sim,
                                    &options(rtol),
                                    1,
                                    &reference,
                                    Command::new(&python)
                                        .env("OPENBLAS_NUM_THREADS", "1")
                                        .arg(&script),
                                )
                            }
                        }
                    };
                    if let Some(t) = timing {
                        s.rounds.push(t);
                    }
                }
            }
        }
        let ours: Vec<(f64, f64)> = series
            .iter()
            .filter(|s| s.solver == "pamexo dopri5" && !s.rounds.is_empty())
            .map(|s| (s.rounds[0].error.0, s.median()))
            .collect();
        println!("| rtol | solver | median time | spread (rounds) | steps | rhs | err (deg) | err (bar) | time / pamexo DOPRI5 at equal angle error |");
        println!("|---|---|---|---|---|---|---|---|---|");
        for s in series.iter().filter(|s| !s.rounds.is_empty()) {
            let t = &s.rounds[0];
            let (lo, hi) = s.spread();
            let ratio = match time_at_error(&ours, t.error.0) {
                Some((tp, true)) => format!("{:.1}", s.median() / tp),
                Some((tp, false)) => format!(
                    ">= {:.1} (less accurate than pamexo at {:e})",
                    s.median() / tp,
                    OUR_RTOLS[0]
                ),
                None => format!(
                    "n/a (more accurate than pamexo at {:e})",
                    OUR_RTOLS[OUR_RTOLS.len() - 1]
                ),
            };
            println!(
                "| {:.0e} | {} | {:.3} ms | {:.3} .. {:.3} ms | {} | {} | {:.2e} | {:.2e} | {} |",
                s.rtol,
                s.solver,
                s.median() * 1e3,
                lo * 1e3,
                hi * 1e3,
                t.steps,
                t.rhs,
                t.error.0,
                t.error.1,
                ratio
            );
        }
    }
}

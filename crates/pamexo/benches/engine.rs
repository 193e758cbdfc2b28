//! `cargo bench --bench engine`: one mode-1 run (t_a = 1.5 s and 0.3 s) and one mode-2 run
//! (5 Hz, 2 s) of the `wrist-paper` preset, timed for pamexo (DOPRI5) beside two outside
//! baselines of the same equations and parameters run from this same command:
//! SUNDIALS CVODE (BDF, C, `benches/baselines/cvode_wrist.c`) and SciPy `solve_ivp` (LSODA,
//! `benches/baselines/scipy_wrist.py`). Each run's error is measured against a
//! tight-tolerance pamexo solution (rtol 1e-12), cross-checked against CVODE at rtol 1e-12.
//!
//! Needs `gcc`, Debian's `libsundials-dev` and `pip install scipy`; a missing baseline is
//! reported and skipped. `PAMEXO_BENCH_QUICK=1` shortens the repetitions.

use pamexo_model::{FlowLaw, ForceLaw, Model, Regularisation};
use pamexo_scenario::Scenario;
use pamexo_sim::{simulate, Method, Simulation, SolverOptions, Trace};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const CASES: &[(&str, &str)] = &[
    ("mode 1, t_a = 1.5 s", "wrist-paper"),
    ("mode 1, t_a = 0.3 s", "wrist-paper-ta0.3"),
    ("mode 2, 5 Hz, 2 s", "wrist-paper-mode2-5hz"),
];

/// Tolerances scaled with rtol: angles 1e-2 rtol rad, rates rtol rad/s, pressures rtol bar.
fn options(rtol: f64) -> SolverOptions {
    SolverOptions {
        method: Method::Dopri5,
        rtol,
        atol_angle: 1e-2 * rtol,
        atol_rate: rtol,
        atol_pressure: 1e5 * rtol,
        ..SolverOptions::default()
    }
}

/// The run's description in the baselines' parameter format.
fn params(sim: &Simulation, o: &SolverOptions, reps: usize) -> String {
    let m: &Model = &sim.model;
    let mut s = String::new();
    let g = m.gas();
    let e = m.environment();
    let k = m.polytropic();
    writeln!(s, "dims {} {}", m.dofs(), m.muscle_count()).unwrap();
    writeln!(s, "gas {:e} {:e}", g.gas_constant, g.gamma).unwrap();
    writeln!(
        s,
        "env {:e} {:e} {:e}",
        e.atmosphere, e.supply, e.temperature
    )
    .unwrap();
    writeln!(
        s,
        "poly {:e} {:e} {:e}",
        k.charging, k.discharging, k.blocked
    )
    .unwrap();
    let r = match m.regularisation() {
        Regularisation::Linear { ratio } => ratio,
        Regularisation::Off => 0.0,
    };
    writeln!(s, "reg {r:e}").unwrap();
    for j in m.joints() {
        writeln!(
            s,
            "joint {:e} {:e} {:e} {:e}",
            j.inertia, j.damping, j.wrist_damping, j.wrist_stiffness
        )
        .unwrap();
    }
    for mu in m.muscles() {
        let (FlowLaw::Orifice { effective_area: cc }, FlowLaw::Orifice { effective_area: cd }) =
            (mu.valve.charge, mu.valve.discharge)
        else {
            panic!("the baselines implement the orifice law only");
        };
        let ForceLaw::Sarosi(c) = mu.force_law else {
            panic!("the baselines implement the Sarosi law only");
        };
        let gm = &mu.geometry;
        writeln!(
            s,
            "muscle {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            gm.rest_length, gm.thread_length, gm.turns, gm.dead_volume, mu.mount_contraction,
            mu.arms[0], mu.arms[1], mu.count, cc, cd, c.a, c.b, c.c, c.d, c.e, c.f
        )
        .unwrap();
    }
    let sw = sim.schedule.switches();
    writeln!(s, "switches {}", sw.len()).unwrap();
    for x in sw {
        let codes: Vec<String> = x.states[..m.muscle_count()]
            .iter()
            .map(|v| v.code().to_string())
            .collect();
        writeln!(s, "{:e} {}", x.time, codes.join(" ")).unwrap();
    }
    writeln!(s, "grid {:e} {:e}", sim.end_time, sim.output_interval).unwrap();
    let y0: Vec<String> = sim.initial_state[..m.state_len()]
        .iter()
        .map(|v| format!("{v:e}"))
        .collect();
    writeln!(s, "y0 {}", y0.join(" ")).unwrap();
    writeln!(
        s,
        "tol {:e} {:e} {:e} {:e}",
        o.rtol, o.atol_angle, o.atol_rate, o.atol_pressure
    )
    .unwrap();
    writeln!(s, "reps {reps}").unwrap();
    s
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
    while samples.len() < 5 || (started.elapsed().as_secs_f64() < budget && samples.len() < 2000) {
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

fn build_cvode(dir: &Path) -> Result<PathBuf, String> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/baselines/cvode_wrist.c");
    let exe = dir.join("cvode_wrist");
    let out = Command::new("gcc")
        .args(["-O2", "-o"])
        .arg(&exe)
        .arg(&src)
        .args([
            "-lsundials_cvode",
            "-lsundials_nvecserial",
            "-lsundials_sunmatrixdense",
            "-lsundials_sunlinsoldense",
            "-lm",
        ])
        .output()
        .map_err(|e| format!("gcc: {e}"))?;
    if out.status.success() {
        Ok(exe)
    } else {
        Err(format!(
            "gcc failed (is libsundials-dev installed?): {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .next()
                .unwrap_or("")
        ))
    }
}

fn scipy_available() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import scipy, numpy; print(scipy.__version__)"])
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err("SciPy is not installed (pip install scipy)".into())
    }
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("engine-bench");
    std::fs::create_dir_all(&dir).unwrap();
    let cvode = build_cvode(&dir);
    let scipy = scipy_available();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/baselines/scipy_wrist.py");
    println!("pamexo engine benchmark (one core, median of repeated runs); errors against a pamexo rtol = 1e-12 reference");
    if let Err(e) = &cvode {
        println!("CVODE baseline skipped: {e}");
    }
    if let Err(e) = &scipy {
        println!("SciPy baseline skipped: {e}");
    }
    println!(
        "{:<22} {:>7} {:<16} {:>12} {:>8} {:>8} {:>12} {:>12} {:>12}",
        "case", "rtol", "solver", "time", "steps", "rhs", "err deg", "err bar", "x pamexo"
    );
    for (label, preset) in CASES {
        let scenario: Scenario = pamexo_scenario::load(preset).expect("preset").0;
        let sim = &scenario.simulation;
        let reference = simulate(sim, &options(1e-12)).expect("reference run");
        // cross-check of the reference with CVODE at the same tight tolerance
        if let Ok(exe) = &cvode {
            let p = dir.join(format!("{preset}-ref.txt"));
            std::fs::write(&p, params(sim, &options(1e-12), 1)).unwrap();
            let out = dir.join(format!("{preset}-ref-cvode.txt"));
            match run_baseline(Command::new(exe).arg(&p).arg(&out), &out, &sim.model, Some(&reference)) {
                Ok((t, _)) => println!("{label:<22} reference check: CVODE at 1e-12 differs from pamexo at 1e-12 by {:.2e} deg, {:.2e} bar", t.error.0, t.error.1),
                Err(e) => println!("{label:<22} reference check failed: {e}"),
            }
        }
        for rtol in [1e-6, 1e-8] {
            let o = options(rtol);
            let ours = time_pamexo(sim, &o, &reference, if quick { 0.2 } else { 2.0 });
            let print = |name: &str, t: &Timing| {
                println!(
                    "{label:<22} {rtol:>7.0e} {name:<16} {:>9.3} ms {:>8} {:>8} {:>12.2e} {:>12.2e} {:>12.1}",
                    t.seconds * 1e3, t.steps, t.rhs, t.error.0, t.error.1, t.seconds / ours.seconds
                )
            };
            print("pamexo dopri5", &ours);
            let p = dir.join(format!("{preset}-{rtol:e}.txt"));
            if let Ok(exe) = &cvode {
                std::fs::write(&p, params(sim, &o, if quick { 5 } else { 51 })).unwrap();
                let out = dir.join(format!("{preset}-{rtol:e}-cvode.txt"));
                match run_baseline(
                    Command::new(exe).arg(&p).arg(&out),
                    &out,
                    &sim.model,
                    Some(&reference),
                ) {
                    Ok((t, _)) => print("CVODE BDF (C)", &t),
                    Err(e) => println!("{label:<22} CVODE failed: {e}"),
                }
            }
            if scipy.is_ok() {
                std::fs::write(&p, params(sim, &o, if quick { 1 } else { 3 })).unwrap();
                let out = dir.join(format!("{preset}-{rtol:e}-scipy.txt"));
                match run_baseline(
                    Command::new("python3")
                        .env("OPENBLAS_NUM_THREADS", "1")
                        .arg(&script)
                        .arg(&p)
                        .arg(&out),
                    &out,
                    &sim.model,
                    Some(&reference),
                ) {
                    Ok((t, _)) => print("SciPy LSODA", &t),
                    Err(e) => println!("{label:<22} SciPy failed: {e}"),
                }
            }
        }
    }
}

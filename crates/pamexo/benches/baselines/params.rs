//! Shared by the benchmarks that run the outside baselines (`engine`, `sweep`): a run's
//! description in the baselines' parameter format, whether SciPy is there, and the timing of
//! whole processes (one run's wall time, medians and spread).

use pamexo_model::{FlowLaw, ForceLaw, Model, Regularisation};
use pamexo_sim::{Simulation, SolverOptions};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The run's description in the baselines' parameter format.
pub fn params(sim: &Simulation, o: &SolverOptions, reps: usize) -> String {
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
        // the force-law scale s folds into the Sarosi coefficients: s · max(F, 0) =
        // max((s a P + s b) e^(c eps) + s d P eps + s e P + s f, 0) for s > 0
        let k = mu.force_scale;
        writeln!(
            s,
            "muscle {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            gm.rest_length, gm.thread_length, gm.turns, gm.dead_volume, mu.mount_contraction,
            mu.arms[0], mu.arms[1], mu.count, cc, cd, k * c.a, k * c.b, c.c, k * c.d, k * c.e, k * c.f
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

/// Whether `python` imports SciPy and NumPy.
pub fn scipy_available(python: &str) -> Result<(), String> {
    let out = Command::new(python)
        .args(["-c", "import scipy, numpy; print(scipy.__version__)"])
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err("SciPy is not installed (pip install scipy)".into())
    }
}

/// Compiles the CVODE baseline into `dir` (needs gcc and libsundials-dev).
pub fn build_cvode(dir: &Path) -> Result<PathBuf, String> {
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

/// The median, lowest and highest of `v` (not empty).
pub fn median_spread(v: &[f64]) -> (f64, f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    (s[s.len() / 2], s[0], s[s.len() - 1])
}

/// The wall time, s, of one process, which must succeed.
pub fn time_process(cmd: &mut Command) -> f64 {
    let t0 = Instant::now();
    let out = cmd.output().expect("runs");
    let t = t0.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    t
}

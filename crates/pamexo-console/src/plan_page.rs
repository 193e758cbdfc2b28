//! The page of `pamexo plan --out`: the best plan's trajectory simulated on the patient's
//! plant (angles, pressures, torques, valves, the moving wrist) against the patient's limits,
//! the request's target band, and the next plans' angles dashed. For an infeasible request it
//! draws the closest plan within every limit, with the range it reaches beside the one asked.

use crate::Error;
use pamexo_report::page::{escape, trace_page_inline};
use pamexo_report::trace::{trace_figures, Band, Decor, Trace, Trajectory};
use pamexo_therapy::planner::{scenario_text, Plan, Request};
use pamexo_therapy::profile::Profile;
use std::path::{Path, PathBuf};

/// Where the page of `--out plans.json` goes: `plans.html` beside it.
pub fn page_path(out: &Path) -> PathBuf {
    out.with_extension("html")
}

/// The trace of `plan` simulated on the patient's plant.
fn simulate_plan(profile: &Profile, request: &Request, plan: &Plan) -> Result<Trace, Error> {
    simulate_settings(profile, request.direction, &plan.settings)
}

/// The run of `settings` in `direction` simulated on the patient's plant, as the planner
/// simulates a candidate: from P_init in both muscles of the pair, at t = 0.
pub fn simulate_settings(
    profile: &Profile,
    direction: pamexo_therapy::planner::Direction,
    settings: &pamexo_therapy::planner::Settings,
) -> Result<Trace, Error> {
    let text = scenario_text(profile, direction, settings).map_err(Error::run)?;
    let s = pamexo_scenario::parse(&text, "plan").map_err(Error::run)?;
    let sim = &s.simulation;
    let trace = pamexo_sim::simulate(sim, &s.solver).map_err(|e| Error::run(e.to_string()))?;
    Ok(crate::trace_of(
        settings.describe(),
        trace.columns(&sim.model, &sim.schedule),
    ))
}

/// The limits, the target and the alternatives around the drawn plan.
fn decor(
    profile: &Profile,
    request: &Request,
    others: Vec<(String, Trace)>,
    reached: Option<f64>,
) -> Decor {
    let (dof, _) = request.direction.dof();
    let target = request.direction.signed(request.angle).to_degrees();
    let tol = request.tolerance.to_degrees();
    let mut targets = vec![Band {
        label: format!("requested {target:+.1} ± {tol:.1} deg"),
        range: (target - tol, target + tol),
        rgb: (214, 39, 40),
    }];
    if let Some(r) = reached {
        let r = request.direction.signed(r).to_degrees();
        targets.push(Band {
            label: format!("reachable 0 to {r:+.2} deg"),
            range: (r.min(0.0), r.max(0.0)),
            rgb: (44, 160, 44),
        });
    }
    let planned = others
        .into_iter()
        .enumerate()
        .filter_map(|(k, (label, t))| {
            let time = t.time().ok()?;
            let theta = t.column(&format!("theta_{dof}_deg"))?;
            Some(Trajectory {
                label,
                dof: dof.to_string(),
                points: time.iter().copied().zip(theta.iter().copied()).collect(),
                // the palette's purple, brown and pink: no DOF's colour
                color: 4 + k % 3,
            })
        })
        .collect();
    Decor {
        planned,
        targets,
        ..crate::patient_decor(profile)
    }
}

/// The page of `plans` (best first), or of the closest plan of an infeasible request (with
/// `infeasible`, the planner's reason).
pub fn page(
    profile: &Profile,
    request: &Request,
    plans: &[Plan],
    infeasible: Option<&str>,
) -> Result<String, Error> {
    let Some(best) = plans.first() else {
        return Err(Error::run("no plan to draw"));
    };
    let trace = simulate_plan(profile, request, best)?;
    let others = plans
        .iter()
        .enumerate()
        .skip(1)
        .take(3)
        .map(|(i, p)| {
            Ok((
                format!("plan {}: {}", i + 1, p.settings.describe()),
                simulate_plan(profile, request, p)?,
            ))
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let reached = infeasible.map(|_| best.prediction.peak_angle);
    let decor = decor(profile, request, others, reached);
    let figures = trace_figures(&trace, None, &decor).map_err(Error::run)?;
    let (title, intro) = match infeasible {
        None => (
            format!("Plan for {}: {}", profile.name, best.settings.describe()),
            format!(
                "<p>The best of {} plans, simulated on the patient's plant, against the patient's limits; the next plans' angles dashed.</p>\n",
                plans.len()
            ),
        ),
        Some(reason) => (
            format!("Infeasible request for {}: the closest plan", profile.name),
            format!(
                "<p><strong>Infeasible:</strong> {}</p>\n<p>Drawn: the closest plan within every limit ({}), and the range it reaches beside the one asked.</p>\n",
                escape(reason),
                escape(&best.settings.describe())
            ),
        ),
    };
    trace_page_inline(&title, &intro, &trace, &figures, &decor).map_err(Error::run)
}

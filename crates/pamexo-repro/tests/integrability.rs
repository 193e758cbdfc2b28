//! Every preset, and seeded random points of the calibration box (the physical ranges the
//! calibration explores, `DEFAULT_BOX`, and an initial pressure from atmosphere to supply), integrate on the exact flow law and on the default
//! regularised one, with DOPRI5 and with `auto`; and the default law stays within 1e-4 of the
//! angle range of the exact law on every preset.

use pamexo_model::Model;
use pamexo_repro::calibrate::DEFAULT_BOX;
use pamexo_scenario::{parse, presets, set_raw, set_value};
use pamexo_sim::{simulate, Trace};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The preset's text with the flow law (`"linear"` or `"off"`), the method and rtol set.
fn variant(text: &str, law: &str, method: &str, rtol: f64) -> String {
    let text = set_raw(text, "valves.regularisation", &format!("{law:?}"), None).unwrap();
    let text = set_raw(&text, "solver.method", &format!("{method:?}"), None).unwrap();
    set_value(&text, "solver.rtol", rtol, None).unwrap()
}

fn run(text: &str, origin: &str) -> Result<(Trace, Model), String> {
    let s = parse(text, origin).map_err(|e| e.to_string())?;
    let trace = simulate(&s.simulation, &s.solver).map_err(|e| format!("{origin}: {e}"))?;
    Ok((trace, s.simulation.model.clone()))
}

/// Largest deviation of each angle from `reference`, over that angle's range (angles whose
/// range is under 1e-3 degree, i.e. that do not move, are left out).
fn angle_deviation(model: &Model, trace: &Trace, reference: &Trace) -> f64 {
    assert_eq!(trace.len(), reference.len());
    (0..model.dofs())
        .filter_map(|d| {
            let angle = |t: &Trace, r: usize| t.state(r)[model.angle_index(d)];
            let (lo, hi) = (0..reference.len()).fold((f64::MAX, f64::MIN), |(lo, hi), r| {
                (lo.min(angle(reference, r)), hi.max(angle(reference, r)))
            });
            let range = hi - lo;
            (range > 1e-3f64.to_radians()).then(|| {
                (0..reference.len())
                    .map(|r| (angle(trace, r) - angle(reference, r)).abs())
                    .fold(0.0, f64::max)
                    / range
            })
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_default_law_is_within_1e_4_of_the_range_of_the_exact_law_on_every_preset() {
    for name in presets::names() {
        let text = presets::text(name).unwrap();
        let (exact, model) = run(&variant(&text, "off", "auto", 1e-9), name).unwrap();
        let (default, _) = run(&variant(&text, "linear", "auto", 1e-9), name).unwrap();
        let d = angle_deviation(&model, &default, &exact);
        println!("{name}: default law {d:.2e} of the angle range from the exact law");
        assert!(d < 1e-4, "{name}: {d:.2e} of the range");
    }
}

#[test]
fn random_points_of_the_calibration_box_integrate_on_both_laws_with_both_methods() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut runs = 0;
    for name in presets::names() {
        let base = presets::text(name).unwrap();
        let mode2 = name.contains("mode2");
        for sample in 0..8 {
            let mut text = base.clone();
            // the box, and the initial pressure between atmosphere and supply
            let initial = ("initial.pressure_bar_abs", 1.0, 6.0, 6.0);
            for (key, lo, hi, _) in DEFAULT_BOX.iter().chain([&initial]) {
                // the reproduction's mode-2 openings are the valves' own in a mode-2 preset
                let key = match key.strip_prefix("reproduction.") {
                    Some(rest) if mode2 => format!("valves.{}", rest.split_once('.').unwrap().1),
                    Some(_) => continue,
                    None if mode2 && key.starts_with("valves.") => continue,
                    // a mode-2 schedule has no hold
                    None if mode2 && *key == "schedule.hold_time_s" => continue,
                    None => key.to_string(),
                };
                // log-uniform for the ranges over a decade, uniform otherwise
                let v = if *lo > 0.0 && hi / lo > 10.0 {
                    (lo.ln() + rng.gen::<f64>() * (hi / lo).ln()).exp()
                } else {
                    lo + rng.gen::<f64>() * (hi - lo)
                };
                text = set_value(&text, &key, v, None)
                    .unwrap_or_else(|e| panic!("{name}: {key} = {v}: {e}"));
            }
            for law in ["off", "linear"] {
                for method in ["dopri5", "auto"] {
                    let origin = format!("{name} sample {sample} ({law}, {method})");
                    let (trace, _) = run(&variant(&text, law, method, 1e-6), &origin)
                        .unwrap_or_else(|e| panic!("{e}\n{text}"));
                    assert!(trace.len() > 1, "{origin}");
                    runs += 1;
                }
            }
        }
    }
    println!("{runs} runs integrated");
}

/// Log-uniform on [lo, hi].
fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    (lo.ln() + rng.gen::<f64>() * (hi / lo).ln()).exp()
}

#[test]
fn random_scenarios_over_the_documented_ranges_integrate_with_the_default_method() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let presets = [
        "wrist-paper",
        "wrist-paper-mode2-5hz",
        "wrist-coupled",
        "wrist-paper-ta0.3",
    ];
    // the corner of the documented ranges that DOPRI5 alone cannot finish (time constant
    // I / B = 1e-9 s) comes first, then random draws
    let mut draws: Vec<Vec<(&str, f64)>> = vec![vec![
        ("joints.fe.inertia_kg_m2", 1e-7),
        ("joints.ru.inertia_kg_m2", 1e-7),
        ("joints.fe.bearing_damping_n_m_s_per_rad", 100.0),
        ("joints.fe.wrist_stiffness_n_m_per_rad", 1000.0),
    ]];
    for _ in 0..31 {
        let zero_or = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| {
            if rng.gen::<bool>() {
                0.0
            } else {
                log_uniform(rng, lo, hi)
            }
        };
        let inertia = log_uniform(&mut rng, 1e-7, 10.0);
        let supply = log_uniform(&mut rng, 1.5, 100.0);
        draws.push(vec![
            ("joints.fe.inertia_kg_m2", inertia),
            ("joints.ru.inertia_kg_m2", inertia),
            (
                "joints.fe.bearing_damping_n_m_s_per_rad",
                zero_or(&mut rng, 1e-3, 100.0),
            ),
            (
                "joints.fe.wrist_damping_n_m_s_per_rad",
                zero_or(&mut rng, 1e-3, 100.0),
            ),
            (
                "joints.fe.wrist_stiffness_n_m_per_rad",
                zero_or(&mut rng, 1e-2, 1000.0),
            ),
            (
                "valves.charge_effective_area_mm2",
                log_uniform(&mut rng, 1e-3, 1000.0),
            ),
            (
                "valves.discharge_effective_area_mm2",
                log_uniform(&mut rng, 1e-3, 1000.0),
            ),
            ("environment.supply_bar_abs", supply),
            (
                "initial.pressure_bar_abs",
                1.0 + rng.gen::<f64>() * (supply - 1.0),
            ),
            ("muscle.force_scale", log_uniform(&mut rng, 1e-2, 100.0)),
            ("muscle.dead_volume_ml", zero_or(&mut rng, 1e-2, 1000.0)),
        ]);
    }
    for (i, draw) in draws.iter().enumerate() {
        let name = presets[i % presets.len()];
        let mut text = presets::text(name).unwrap();
        for (key, v) in draw {
            text = set_value(&text, key, *v, None).unwrap();
        }
        let origin = format!("{name}, draw {i}");
        let (trace, _) = run(&text, &origin).unwrap_or_else(|e| panic!("{e}\n{draw:?}"));
        assert!(trace.len() > 1, "{origin}");
    }
}

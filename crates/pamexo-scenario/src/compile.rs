//! Checks a [`ScenarioSpec`] key by key and compiles it into a [`Simulation`] and
//! [`SolverOptions`] (SI units, compiled model).

mod passive;

pub use passive::passive_wrist;

mod checker;
mod locate;
mod plant;
mod run;
mod safety;

use checker::*;
pub use checker::{key_bounds, readable, KeyBound};
pub use locate::locate;
use locate::*;
pub use plant::muscle_names;
use plant::*;
use run::*;
pub use safety::SafetyValves;
use safety::*;

use crate::error::ScenarioError;
use crate::spec::*;
use pamexo_model::muscle::TonduLopezParameters;
use pamexo_model::{
    Environment, FlowControlValve, FlowLaw, ForceLaw, Gas, Geometry, Joint, Model, MuscleSpec,
    Polytropic, Regularisation, ReliefValve, SarosiCoefficients, ValveState, BAR, MAX_DOF,
    MAX_MUSCLES, MAX_STATE,
};
use pamexo_sim::schedule::Switch;
use pamexo_sim::{Method, Schedule, Simulation, SolverOptions};

/// 1 l/(s·bar) (ANR) in m³/(s·Pa).
const L_PER_S_BAR: f64 = 1e-3 / 1e5;

/// A checked, compiled scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name from `[scenario]`.
    pub name: String,
    /// Description from `[scenario]`.
    pub description: String,
    /// Model, schedule, initial state and output grid.
    pub simulation: Simulation,
    /// Integrator settings.
    pub solver: SolverOptions,
    /// The safety valves a supervisor commands (`[safety]`).
    pub safety: SafetyValves,
    /// The spec it was compiled from.
    pub spec: ScenarioSpec,
}

/// Parses and compiles scenario text; `origin` names the file in errors.
pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
    // the plain parse first; only a failed one runs again to learn the failing key's path
    // (tracking the path costs a tenth of a short run's start)
    let spec: ScenarioSpec = match serde::Deserialize::deserialize(toml::Deserializer::new(text)) {
        Ok(spec) => spec,
        Err(first) => return Err(parse_error(text, origin, first)),
    };
    compile(spec, origin).map_err(|e| match e {
        ScenarioError::Field {
            origin,
            key,
            value,
            allowed,
        } => {
            let origin = match locate(text, &key) {
                Some(line) => format!("{origin}:{line}"),
                None => origin,
            };
            ScenarioError::Field {
                origin,
                key,
                value,
                allowed,
            }
        }
        other => other,
    })
}

/// Most rows of a trace (about 600 MB of CSV).
pub const MAX_OUTPUT_ROWS: f64 = 5e6;

/// Most fixed steps of an RK4 run (a bound on its run time: minutes, not hours).
pub const MAX_FIXED_STEPS: f64 = 1e9;

/// The shortest non-zero time a schedule or run may name, s: shorter ones cannot be resolved
/// next to the valves' millisecond responses, and 1e-308 s would stall the integrator.
pub const MIN_TIME_S: f64 = 1e-6;

/// The longest run, s (11.6 days).
pub const MAX_RUN_S: f64 = 1e6;

/// Checks every key of `spec` and compiles it, section by section in the file's order (so the
/// first error reported is the first in the file). `origin` names the file in errors.
pub fn compile(spec: ScenarioSpec, origin: &str) -> Result<Scenario, ScenarioError> {
    compile_checked(
        spec,
        &Checker {
            origin,
            bounds: None,
        },
    )
}

fn compile_checked(spec: ScenarioSpec, c: &Checker) -> Result<Scenario, ScenarioError> {
    let amb = environment(c, &spec.environment)?;
    let polytropic = chamber(c, &spec.chamber, amb.gamma)?;
    let plant = &spec.plant;
    let count = plant_layout(c, plant)?;
    let joints = joints(c, &spec.joints, plant)?;
    let m = &spec.muscle;
    let force_law = force_law(c, m)?;
    if let Some(r) = &spec.reproduction {
        reproduction_openings(c, r)?;
    }
    let force_scale = c.range(
        "muscle.force_scale",
        m.force_scale,
        (0.0, false),
        (100.0, true),
        "(a factor on the force law)",
    )?;
    let names = muscle_names(plant);
    let (regularisation, delay) = valve_settings(c, &spec.valves, &names)?;
    force_scales_per_muscle(c, m, &names)?;
    let muscles = muscle_specs(c, &spec, &names, &joints, force_law, (force_scale, count))?;
    let model = Model::new(
        Gas {
            gas_constant: amb.r_gas,
            gamma: amb.gamma,
        },
        Environment {
            atmosphere: amb.atmosphere * BAR,
            supply: amb.supply * BAR,
            temperature: amb.temperature,
        },
        polytropic,
        regularisation,
        joints,
        muscles,
    )
    .map_err(|e| c.err("(model)", "-", e.to_string()))?;
    let (model, safety_valves) = safety(c, &spec.safety, model, amb.atmosphere)?;
    let model = passive::passive(c, &spec.passive, &spec.joints, model)?;
    let initial_state = initial_state(c, &spec.initial, plant, &names, &model)?;
    let schedule = schedule(c, &spec.schedule, &names, delay)?;
    let (end_time, output_interval) = output_grid(c, &spec.simulation, &schedule)?;
    let solver = solver_options(c, &spec.solver, end_time)?;
    Ok(Scenario {
        name: spec.scenario.name.clone(),
        description: spec.scenario.description.clone(),
        simulation: Simulation {
            model,
            schedule,
            initial_state,
            end_time,
            output_interval,
        },
        solver,
        safety: safety_valves,
        spec,
    })
}

/// `[environment]`: the ambient air and the gas, as checked (bar abs, K, J/(kg·K)).
struct Ambient {
    atmosphere: f64,
    supply: f64,
    temperature: f64,
    r_gas: f64,
    gamma: f64,
}

/// Checks `[environment]`.
fn environment(c: &Checker, e: &EnvironmentSpec) -> Result<Ambient, ScenarioError> {
    let atmosphere = c.range(
        "environment.atmosphere_bar_abs",
        e.atmosphere_bar_abs,
        (0.0, false),
        (10.0, true),
        "bar abs (above vacuum; 1.013 at sea level)",
    )?;
    let supply = c.range(
        "environment.supply_bar_abs",
        e.supply_bar_abs,
        (atmosphere, true),
        (100.0, true),
        "bar abs (the supply must not be below the atmosphere)",
    )?;
    let temperature = c.positive("environment.temperature_k", e.temperature_k, "K")?;
    let r_gas = c.positive(
        "environment.gas_constant_j_per_kg_k",
        e.gas_constant_j_per_kg_k,
        "J/(kg·K)",
    )?;
    let gamma = c.range("environment.gamma", e.gamma, (1.0, false), (2.0, true), "")?;
    Ok(Ambient {
        atmosphere,
        supply,
        temperature,
        r_gas,
        gamma,
    })
}

/// Checks `[chamber]`: each polytropic index between isothermal (1) and adiabatic (`gamma`).
fn chamber(c: &Checker, ch: &ChamberSpec, gamma: f64) -> Result<Polytropic, ScenarioError> {
    let idx = |key: &str, v: f64| {
        c.range(
            key,
            v,
            (1.0, true),
            (gamma, true),
            "(between isothermal 1 and adiabatic gamma)",
        )
    };
    Ok(Polytropic {
        charging: idx("chamber.charging_index", ch.charging_index.unwrap_or(gamma))?,
        discharging: idx("chamber.discharging_index", ch.discharging_index)?,
        blocked: idx("chamber.blocked_index", ch.blocked_index)?,
    })
}

#[cfg(test)]
mod tests {
    use super::{compile, locate, parse};
    use crate::keys::set_f64;

    fn wrist() -> crate::spec::ScenarioSpec {
        let text = crate::presets::text("wrist-paper").unwrap();
        parse(&text, "wrist-paper").unwrap().spec
    }

    fn refusal(spec: crate::spec::ScenarioSpec) -> String {
        compile(spec, "s.toml").unwrap_err().to_string()
    }

    #[test]
    fn angles_no_muscle_can_take_and_vanishing_times_are_refused_with_their_key() {
        let e = refusal(set_f64(&wrist(), "initial.angles_deg.fe", 89.999).unwrap());
        assert!(
            e.contains("s.toml: initial.angles_deg.fe = 89.999: stretches fe_flex")
                && e.contains("beyond its thread length")
                && e.contains("from -17.7"),
            "{e}"
        );
        // inside the reach it compiles
        compile(
            set_f64(&wrist(), "initial.angles_deg.fe", 15.0).unwrap(),
            "s",
        )
        .unwrap();
        let e = refusal(set_f64(&wrist(), "schedule.actuation_time_s", 1e-308).unwrap());
        assert!(
            e.contains("schedule.actuation_time_s = 1e-308: must be 1e-6 s"),
            "{e}"
        );
        let e = refusal(set_f64(&wrist(), "schedule.hold_time_s", 1e-308).unwrap());
        assert!(
            e.contains("schedule.hold_time_s = 1e-308: must be 0 or 1e-6 s"),
            "{e}"
        );
        let e = refusal(set_f64(&wrist(), "simulation.settle_time_s", 1e-300).unwrap());
        assert!(e.contains("simulation.settle_time_s"), "{e}");
        let text = crate::presets::text("wrist-paper-mode2-0.5hz").unwrap();
        let mode2 = parse(&text, "m2").unwrap().spec;
        let e = refusal(set_f64(&mode2, "schedule.frequency_hz", 1e-308).unwrap());
        assert!(
            e.contains("schedule.frequency_hz = 1e-308: gives") && e.contains("at most 1e6 s"),
            "{e}"
        );
    }

    #[test]
    fn one_muscle_takes_its_own_geometry() {
        let spec = set_f64(&wrist(), "muscle.muscles.ru_uln.rest_length_m", 0.2).unwrap();
        let spec = set_f64(&spec, "muscle.muscles.ru_uln.dead_volume_ml", 3.0).unwrap();
        let spec = set_f64(&spec, "muscle.muscles.fe_flex.rest_braid_angle_deg", 25.0).unwrap();
        let spec = set_f64(
            &spec,
            "muscle.muscles.fe_flex.mount_contraction_percent",
            7.0,
        )
        .unwrap();
        let shared = compile(wrist(), "shared").unwrap();
        let mixed = compile(spec, "mixed").unwrap();
        let (a, b) = (&shared.simulation.model, &mixed.simulation.model);
        let m = |model: &pamexo_model::Model, name: &str| {
            model.muscles()[model.muscle_index(name).unwrap()].clone()
        };
        let (uln, uln0) = (m(b, "ru_uln"), m(a, "ru_uln"));
        assert_eq!(uln.geometry.rest_length, 0.2);
        assert!((uln.geometry.dead_volume - 3e-6).abs() < 1e-12);
        // the same rest shape on a shorter muscle: its braid scales with it
        assert!(uln.geometry.thread_length < uln0.geometry.thread_length);
        let (flex, flex0) = (m(b, "fe_flex"), m(a, "fe_flex"));
        // alpha0 alone: the shared diameter kept, another braid
        assert!(flex.geometry.turns != flex0.geometry.turns);
        assert_eq!(flex.geometry.rest_length, flex0.geometry.rest_length);
        assert!((flex.mount_contraction - 0.07).abs() < 1e-12);
        for name in ["fe_ext", "ru_rad"] {
            assert_eq!(m(a, name), m(b, name), "{name} keeps the shared geometry");
        }
    }

    #[test]
    fn bad_per_muscle_geometry_names_its_key() {
        let err = |key: &str, v: f64| {
            let spec = set_f64(&wrist(), key, v).unwrap();
            compile(spec, "w").unwrap_err().to_string()
        };
        let e = err("muscle.muscles.nobody.rest_length_m", 0.2);
        assert!(
            e.contains("muscle.muscles.nobody") && e.contains("fe_ext"),
            "{e}"
        );
        let e = err("muscle.muscles.ru_rad.rest_length_m", -0.2);
        assert!(
            e.contains("muscle.muscles.ru_rad.rest_length_m") && e.contains("-0.2"),
            "{e}"
        );
        // the other braid form, given half: the shared rest shape is replaced, so it is incomplete
        let e = err("muscle.muscles.ru_rad.turns", 2.0);
        assert!(
            e.contains("muscle.muscles.ru_rad") && e.contains("thread_length_m and turns"),
            "{e}"
        );
        let e = err("muscle.muscles.ru_rad.mount_contraction_percent", 60.0);
        assert!(
            e.contains("muscle.muscles.ru_rad.mount_contraction_percent"),
            "{e}"
        );
    }

    #[test]
    fn keys_are_located_by_line() {
        let text = "[a]\nx = 1\n[joints.fe]\ninertia = 2\n[joints.ru]\ninertia = 3\n[[s.entries]]\nt = 0\n[[s.entries]]\nt = 1\n";
        assert_eq!(locate(text, "joints.ru.inertia"), Some(6));
        assert_eq!(locate(text, "joints.fe.inertia"), Some(4));
        assert_eq!(locate(text, "s.entries[1].t"), Some(10));
        assert_eq!(locate(text, "a.x"), Some(2));
        assert_eq!(locate(text, "a.missing"), Some(1));
        assert_eq!(locate(text, "nowhere.at.all"), None);
    }
}

//! Checks a [`ScenarioSpec`] key by key and compiles it into a [`Simulation`] and
//! [`SolverOptions`] (SI units, compiled model).

mod passive;

pub use passive::passive_wrist;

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

/// The error of a scenario text that does not parse (`first`): the key's path (from a second,
/// tracked parse, which fails the same way) at its line.
fn parse_error(text: &str, origin: &str, first: toml::de::Error) -> ScenarioError {
    let deserializer = toml::Deserializer::new(text);
    let e = match serde_path_to_error::deserialize::<_, ScenarioSpec>(deserializer) {
        Err(e) => e,
        Ok(_) => return ScenarioError::parse(origin, String::new(), first.to_string().trim()),
    };
    let key = e.path().to_string();
    let message = e.into_inner().to_string().trim().to_string();
    // a schedule error names its key inside the table: report the full key at its line
    if let Some((inner, rest)) = message
        .split_once(crate::spec::SCHEDULE_KEY_PREFIX)
        .and_then(|(_, r)| r.split_once("`: "))
    {
        let key = format!("schedule.{inner}");
        let origin = match locate(text, &key) {
            Some(line) => format!("{origin}:{line}"),
            None => origin.to_string(),
        };
        return ScenarioError::Parse {
            origin,
            key,
            message: rest.trim().to_string(),
        };
    }
    ScenarioError::parse(origin, key, &message)
}

/// The 1-based line of a dotted key path such as `joints.fe.inertia_kg_m2` or
/// `schedule.entries[2].time_s` in a TOML text, or of its closest parent that can be found.
pub fn locate(text: &str, key: &str) -> Option<usize> {
    let mut parts: Vec<&str> = key.split('.').collect();
    while !parts.is_empty() {
        if let Some(line) = locate_exact(text, &parts) {
            return Some(line);
        }
        parts.pop();
    }
    None
}

fn locate_exact(text: &str, parts: &[&str]) -> Option<usize> {
    // split a trailing array index off the table part: entries[2]
    let (table_parts, leaf) = parts.split_at(parts.len() - 1);
    let leaf = leaf[0];
    let mut table = String::new();
    let mut nth = 0usize;
    for (i, p) in table_parts.iter().enumerate() {
        if i > 0 {
            table.push('.');
        }
        match p.split_once('[') {
            Some((name, idx)) => {
                table.push_str(name);
                nth = idx.trim_end_matches(']').parse().ok()?;
            }
            None => table.push_str(p),
        }
    }
    let leaf_name = leaf.split('[').next()?;
    let mut in_table = table.is_empty();
    let mut seen = 0usize;
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            let name = line.trim_start_matches('[').split(']').next()?.trim();
            if line.starts_with("[[") && name == table {
                in_table = seen == nth;
                seen += 1;
            } else {
                in_table = name == table;
            }
            // the leaf itself may be a table header
            let full = if table.is_empty() {
                leaf_name.to_string()
            } else {
                format!("{table}.{leaf_name}")
            };
            if name == full {
                return Some(n + 1);
            }
            continue;
        }
        if in_table {
            if let Some((k, _)) = line.split_once('=') {
                if k.trim() == leaf_name {
                    return Some(n + 1);
                }
            }
        }
    }
    None
}

/// Builds field errors for one origin.
struct Checker<'a> {
    origin: &'a str,
    /// Where each range check's bounds are recorded, when asked ([`key_bounds`]).
    bounds: Option<&'a std::cell::RefCell<Vec<KeyBound>>>,
}

/// The range a key was checked against when a scenario compiled: what an FMU declares as a
/// parameter's min and max. Open ends are given as the bound itself.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyBound {
    /// The dotted key.
    pub key: String,
    /// Its least allowed value (−inf: none).
    pub min: f64,
    /// Its largest allowed value (+inf: none).
    pub max: f64,
}

/// Compiles `spec` as [`compile`] does and returns, with the scenario, the range of every key
/// that was checked against one (in check order; a key checked twice keeps its tighter range).
pub fn key_bounds(
    spec: ScenarioSpec,
    origin: &str,
) -> Result<(Scenario, Vec<KeyBound>), ScenarioError> {
    let cell = std::cell::RefCell::new(Vec::new());
    let scenario = compile_checked(
        spec,
        &Checker {
            origin,
            bounds: Some(&cell),
        },
    )?;
    Ok((scenario, cell.into_inner()))
}

/// A number as a reader wants it in a message: `1e-14` and `1e308`, not 14 zeros or 309
/// digits; ordinary magnitudes as written (`0.25`, `1500`).
pub fn readable(v: f64) -> String {
    let a = v.abs();
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

impl Checker<'_> {
    fn err(
        &self,
        key: impl Into<String>,
        value: impl ToString,
        allowed: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Field {
            origin: self.origin.to_string(),
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }

    /// `lo < v` (or `lo <= v` when `lo_incl`) and `v < hi` (or `<=`), finite.
    fn range(
        &self,
        key: &str,
        v: f64,
        lo: (f64, bool),
        hi: (f64, bool),
        unit: &str,
    ) -> Result<f64, ScenarioError> {
        if let Some(b) = self.bounds {
            record(&mut b.borrow_mut(), key, lo.0, hi.0);
        }
        let lo_ok = if lo.1 { v >= lo.0 } else { v > lo.0 };
        let hi_ok = if hi.1 { v <= hi.0 } else { v < hi.0 };
        if v.is_finite() && lo_ok && hi_ok {
            Ok(v)
        } else {
            let l = if lo.1 { "[" } else { "(" };
            let h = if hi.1 { "]" } else { ")" };
            let hi_s = if hi.0.is_infinite() {
                "inf".to_string()
            } else {
                readable(hi.0)
            };
            Err(self.err(
                key,
                readable(v),
                format!(
                    "must lie in {l}{}, {hi_s}{h}{}",
                    readable(lo.0),
                    if unit.is_empty() {
                        String::new()
                    } else {
                        format!(" {unit}")
                    }
                ),
            ))
        }
    }

    fn positive(&self, key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
        self.range(key, v, (0.0, false), (f64::INFINITY, false), unit)
    }

    fn non_negative(&self, key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
        self.range(key, v, (0.0, true), (f64::INFINITY, false), unit)
    }

    /// The bounds of a check that is not [`Checker::range`]'s, for [`key_bounds`].
    fn note(&self, key: &str, min: f64, max: f64) {
        if let Some(b) = self.bounds {
            record(&mut b.borrow_mut(), key, min, max);
        }
    }

    /// A time (s): 0 where `zero` allows it, else at least [`MIN_TIME_S`], and at most `max`.
    fn time(&self, key: &str, v: f64, zero: bool, max: f64) -> Result<f64, ScenarioError> {
        self.note(key, if zero { 0.0 } else { MIN_TIME_S }, max);
        if v.is_finite() && ((zero && v == 0.0) || (MIN_TIME_S..=max).contains(&v)) {
            return Ok(v);
        }
        Err(self.err(
            key,
            readable(v),
            format!(
                "must be {}{MIN_TIME_S:e} s (a microsecond, far below any valve's response) to {max} s",
                if zero { "0 or " } else { "" }
            ),
        ))
    }

    fn required(&self, key: &str, v: Option<f64>, why: &str) -> Result<f64, ScenarioError> {
        v.ok_or_else(|| self.err(key, "(missing)", format!("required {why}")))
    }
}

/// Muscle names and signed arm directions per structure: (name, s_fe, s_ru).
fn layout(structure: Structure, dofs: &[String]) -> Vec<(String, [f64; MAX_DOF])> {
    match structure {
        Structure::Pairs => {
            let mut out = Vec::new();
            for (k, d) in dofs.iter().enumerate() {
                let (pos, neg) = if d == "fe" {
                    ("fe_ext", "fe_flex")
                } else {
                    ("ru_uln", "ru_rad")
                };
                let mut a = [0.0; MAX_DOF];
                a[k] = 1.0;
                out.push((pos.to_string(), a));
                a[k] = -1.0;
                out.push((neg.to_string(), a));
            }
            out
        }
        Structure::Coupled => vec![
            ("upper_ulnar".into(), [1.0, 1.0]),
            ("upper_radial".into(), [1.0, -1.0]),
            ("lower_ulnar".into(), [-1.0, 1.0]),
            ("lower_radial".into(), [-1.0, -1.0]),
        ],
    }
}

/// Names of the muscles a plant section creates, in model order.
pub fn muscle_names(plant: &PlantSpec) -> Vec<String> {
    layout(plant.structure, &plant.dofs)
        .into_iter()
        .map(|(n, _)| n)
        .collect()
}

fn flow_laws(
    c: &Checker,
    law: FlowLawName,
    shared: &ConductanceSpec,
    own: Option<&ConductanceSpec>,
    key_shared: &str,
    key_own: &str,
) -> Result<FlowControlValve, ScenarioError> {
    // a per-muscle value overrides the shared one; errors name where the value came from
    let pick = |f: fn(&ConductanceSpec) -> Option<f64>, name: &str| -> (Option<f64>, String) {
        match own.and_then(f) {
            Some(v) => (Some(v), format!("{key_own}.{name}")),
            None => (f(shared), format!("{key_shared}.{name}")),
        }
    };
    let side = |area: fn(&ConductanceSpec) -> Option<f64>,
                area_name: &str,
                cond: fn(&ConductanceSpec) -> Option<f64>,
                cond_name: &str,
                ratio: fn(&ConductanceSpec) -> Option<f64>,
                ratio_name: &str|
     -> Result<FlowLaw, ScenarioError> {
        match law {
            FlowLawName::Orifice => {
                let (v, key) = pick(area, area_name);
                let v = c.required(&key, v, "for law = \"orifice\"")?;
                let v = c.range(
                    &key,
                    v,
                    (0.0, false),
                    (1000.0, true),
                    "mm² (a zero conductance never moves air; 1000 mm² is a 36 mm bore)",
                )?;
                Ok(FlowLaw::Orifice {
                    effective_area: v * 1e-6,
                })
            }
            FlowLawName::Iso6358 => {
                let (v, key) = pick(cond, cond_name);
                let v = c.required(&key, v, "for law = \"iso6358\"")?;
                let v = c.range(
                    &key,
                    v,
                    (0.0, false),
                    (1000.0, true),
                    "l/(s·bar) (a zero conductance never moves air)",
                )?;
                let (b, key_b) = pick(ratio, ratio_name);
                let b = c.required(&key_b, b, "for law = \"iso6358\"")?;
                let b = c.range(&key_b, b, (0.0, true), (1.0, false), "")?;
                Ok(FlowLaw::Iso6358 {
                    sonic_conductance: v * L_PER_S_BAR,
                    critical_ratio: b,
                })
            }
        }
    };
    Ok(FlowControlValve {
        charge: side(
            |s| s.charge_effective_area_mm2,
            "charge_effective_area_mm2",
            |s| s.charge_sonic_conductance_l_per_s_bar,
            "charge_sonic_conductance_l_per_s_bar",
            |s| s.charge_critical_ratio,
            "charge_critical_ratio",
        )?,
        discharge: side(
            |s| s.discharge_effective_area_mm2,
            "discharge_effective_area_mm2",
            |s| s.discharge_sonic_conductance_l_per_s_bar,
            "discharge_sonic_conductance_l_per_s_bar",
            |s| s.discharge_critical_ratio,
            "discharge_critical_ratio",
        )?,
    })
}

fn muscle_indices(
    c: &Checker,
    key: &str,
    names: &[String],
    all: &[String],
) -> Result<Vec<usize>, ScenarioError> {
    names
        .iter()
        .enumerate()
        .map(|(j, n)| {
            all.iter().position(|m| m == n).ok_or_else(|| {
                c.err(
                    format!("{key}[{j}]"),
                    format!("{n:?}"),
                    format!("must name a muscle of the plant: {}", all.join(", ")),
                )
            })
        })
        .collect()
}

/// The geometry of one muscle from its keys under `prefix` (`muscle` or
/// `muscle.muscles.<name>`): the rest length L0 (Eq. 4), the braid of Eq. (7) from B and n or
/// from the rest shape (alpha0, D0) with B = L0 / cos(alpha0), n = B sin(alpha0) / (pi D0),
/// the dead volume, and the mount contraction eps_mount (fraction).
fn muscle_geometry(
    c: &Checker,
    prefix: &str,
    m: &MuscleShape,
) -> Result<(Geometry, f64), ScenarioError> {
    let key = |leaf: &str| format!("{prefix}.{leaf}");
    let rest_length = c.range(
        &key("rest_length_m"),
        m.rest_length_m,
        (0.0, false),
        (5.0, true),
        "m",
    )?;
    let dead_volume = c.non_negative(&key("dead_volume_ml"), m.dead_volume_ml, "ml")? * 1e-6;
    let both =
        "give either thread_length_m and turns, or rest_braid_angle_deg and rest_diameter_mm";
    let mut g = match (
        m.thread_length_m,
        m.turns,
        m.rest_braid_angle_deg,
        m.rest_diameter_mm,
    ) {
        (Some(b), Some(n), None, None) => {
            if !(b.is_finite() && b > rest_length) {
                return Err(c.err(key("thread_length_m"), b, format!("must exceed the rest length {} = {rest_length} m (B <= L leaves no volume)", key("rest_length_m"))));
            }
            Geometry {
                rest_length,
                thread_length: b,
                turns: c.positive(&key("turns"), n, "turns")?,
                dead_volume,
            }
        }
        (None, None, Some(angle), Some(d)) => {
            let angle = c.range(
                &key("rest_braid_angle_deg"),
                angle,
                (0.0, false),
                (54.7356, false),
                "deg (below the braid's 54.7-degree limit, where the muscle cannot contract)",
            )?;
            let d = c.range(
                &key("rest_diameter_mm"),
                d,
                (0.0, false),
                (1000.0, true),
                "mm",
            )?;
            Geometry::from_rest_shape(rest_length, d * 1e-3, angle.to_radians())
        }
        (b, n, a, d) => {
            let given: Vec<&str> = [
                ("thread_length_m", b),
                ("turns", n),
                ("rest_braid_angle_deg", a),
                ("rest_diameter_mm", d),
            ]
            .iter()
            .filter(|(_, v)| v.is_some())
            .map(|(k, _)| *k)
            .collect();
            return Err(c.err(prefix, format!("[{}]", given.join(", ")), both));
        }
    };
    g.dead_volume = dead_volume;
    let mount = c.range(
        &key("mount_contraction_percent"),
        m.mount_contraction_percent,
        (0.0, true),
        (100.0 * g.max_geometric_contraction(), false),
        "% (up to the braid's 54.7-degree limit)",
    )? / 100.0;
    Ok((g, mount))
}

/// The geometry and mount contraction of every muscle of `names`: the shared `[muscle]` one,
/// or its `[muscle.muscles.<name>]` keys laid over it. A table that names no muscle is refused.
fn muscle_geometries(
    c: &Checker,
    m: &MuscleSpecToml,
    names: &[String],
) -> Result<Vec<(Geometry, f64)>, ScenarioError> {
    tables_name_muscles(c, "muscle.muscles", m.muscles.keys(), names)?;
    names
        .iter()
        .map(|name| match m.muscles.contains_key(name) {
            true => muscle_geometry(c, &format!("muscle.muscles.{name}"), &m.shape_of(name)),
            false => muscle_geometry(c, "muscle", &m.shape()),
        })
        .collect()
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

/// The valves of `[safety]` that a supervisor commands (the relief valves act by themselves and
/// live in the model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyValves {
    /// Time from the supply shut-off command until the supply line is at atmosphere, s.
    pub shutoff_response: f64,
    /// Effective area of each muscle's dump valve, m² (0: none).
    pub muscle_dump_area: f64,
    /// Time from the dump command until the dump valves are open, s.
    pub muscle_dump_response: f64,
}

/// `[safety]`: the relief valves go into the model; the commanded valves are returned for
/// whoever drives the plant.
fn safety(
    c: &Checker,
    s: &SafetySpec,
    model: Model,
    atmosphere_bar: f64,
) -> Result<(Model, SafetyValves), ScenarioError> {
    let ms = |key: &str, v: f64| {
        c.range(key, v, (0.0, true), (1000.0, true), "ms")
            .map(|x| x * 1e-3)
    };
    let valves = SafetyValves {
        shutoff_response: ms("safety.shutoff_response_ms", s.shutoff_response_ms)?,
        muscle_dump_area: c.range(
            "safety.muscle_dump_area_mm2",
            s.muscle_dump_area_mm2,
            (0.0, true),
            (100.0, true),
            "mm² (0: no dump valves)",
        )? * 1e-6,
        muscle_dump_response: ms("safety.muscle_dump_response_ms", s.muscle_dump_response_ms)?,
    };
    let Some(p) = s.relief_pressure_bar_abs else {
        return Ok((model, valves));
    };
    let relief = ReliefValve {
        cracking: c.range(
            "safety.relief_pressure_bar_abs",
            p,
            (atmosphere_bar, false),
            (100.0, true),
            "bar abs (above the atmosphere)",
        )? * BAR,
        full_lift: c.range(
            "safety.relief_full_lift_mbar",
            s.relief_full_lift_mbar,
            (0.0, false),
            (1000.0, true),
            "mbar",
        )? * 100.0,
        area: c.range(
            "safety.relief_area_mm2",
            s.relief_area_mm2,
            (0.0, false),
            (100.0, true),
            "mm²",
        )? * 1e-6,
    };
    let model = model
        .with_relief(Some(relief))
        .map_err(|e| c.err("safety", "-", e.to_string()))?;
    Ok((model, valves))
}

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

/// A key's range into `bounds`, the tighter where the key is there already.
fn record(bounds: &mut Vec<KeyBound>, key: &str, min: f64, max: f64) {
    match bounds.iter_mut().find(|b| b.key == key) {
        Some(b) => {
            b.min = b.min.max(min);
            b.max = b.max.min(max);
        }
        None => bounds.push(KeyBound {
            key: key.to_string(),
            min,
            max,
        }),
    }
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

/// Every key under `table` must name a muscle of the plant.
fn tables_name_muscles<'k>(
    c: &Checker,
    table: &str,
    mut keys: impl Iterator<Item = &'k String>,
    names: &[String],
) -> Result<(), ScenarioError> {
    match keys.find(|k| !names.contains(k)) {
        Some(name) => Err(c.err(
            format!("{table}.{name}"),
            "(table)",
            format!("names no muscle of the plant: {}", names.join(", ")),
        )),
        None => Ok(()),
    }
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

/// Checks `[plant]`: its DOFs and structure; returns the muscles per side.
fn plant_layout(c: &Checker, plant: &PlantSpec) -> Result<f64, ScenarioError> {
    if plant.dofs.is_empty() || plant.dofs.len() > MAX_DOF {
        return Err(c.err(
            "plant.dofs",
            format!("{:?}", plant.dofs),
            "must list 1 or 2 of \"fe\", \"ru\"",
        ));
    }
    for (j, d) in plant.dofs.iter().enumerate() {
        if d != "fe" && d != "ru" {
            return Err(c.err(
                format!("plant.dofs[{j}]"),
                format!("{d:?}"),
                "must be \"fe\" (flexion/extension) or \"ru\" (radial/ulnar)",
            ));
        }
        if plant.dofs[..j].contains(d) {
            return Err(c.err(
                format!("plant.dofs[{j}]"),
                format!("{d:?}"),
                "is listed twice",
            ));
        }
    }
    if plant.structure == Structure::Coupled && plant.dofs != ["fe", "ru"] {
        return Err(c.err(
            "plant.dofs",
            format!("{:?}", plant.dofs),
            "must be [\"fe\", \"ru\"] for structure = \"coupled\"",
        ));
    }
    let count = c.range(
        "plant.muscles_per_side",
        f64::from(plant.muscles_per_side),
        (1.0, true),
        (16.0, true),
        "",
    )?;
    if plant.structure == Structure::Coupled && count != 1.0 {
        return Err(c.err(
            "plant.muscles_per_side",
            count,
            "must be 1 for structure = \"coupled\" (each of its four muscles is one real muscle)",
        ));
    }
    Ok(count)
}

/// Checks `[joints.<dof>]`: one table per DOF of `plant` and none other (the joint of Eq. 11).
fn joints(
    c: &Checker,
    joints_spec: &std::collections::BTreeMap<String, JointSpec>,
    plant: &PlantSpec,
) -> Result<Vec<(String, Joint)>, ScenarioError> {
    for name in joints_spec.keys() {
        if !plant.dofs.contains(name) {
            return Err(c.err(
                format!("joints.{name}"),
                "(table)",
                format!("names no DOF of the plant ({})", plant.dofs.join(", ")),
            ));
        }
    }
    let mut joints = Vec::new();
    for d in &plant.dofs {
        let j = joints_spec.get(d).ok_or_else(|| {
            c.err(
                format!("joints.{d}"),
                "(missing)",
                "every DOF of the plant needs its joint table",
            )
        })?;
        let k = |f: &str| format!("joints.{d}.{f}");
        joints.push((
            d.clone(),
            Joint {
                // physical bounds of a joint of the body's size: a mass moment of inertia from
                // a finger's to a leg's, damping and stiffness far beyond any wrist's (Eq. 11)
                inertia: c.range(
                    &k("inertia_kg_m2"),
                    j.inertia_kg_m2,
                    (1e-7, true),
                    (10.0, true),
                    "kg·m²",
                )?,
                damping: c.range(
                    &k("bearing_damping_n_m_s_per_rad"),
                    j.bearing_damping_n_m_s_per_rad,
                    (0.0, true),
                    (100.0, true),
                    "N·m·s/rad",
                )?,
                wrist_damping: c.range(
                    &k("wrist_damping_n_m_s_per_rad"),
                    j.wrist_damping_n_m_s_per_rad,
                    (0.0, true),
                    (100.0, true),
                    "N·m·s/rad",
                )?,
                wrist_stiffness: c.range(
                    &k("wrist_stiffness_n_m_per_rad"),
                    j.wrist_stiffness_n_m_per_rad,
                    (0.0, true),
                    (1000.0, true),
                    "N·m/rad",
                )?,
                radius: c.range(&k("radius_m"), j.radius_m, (0.0, false), (1.0, true), "m")?,
            },
        ));
    }
    Ok(joints)
}

/// Checks `[muscle]`'s force law: its coefficients, and a finite force over 0-10 bar and
/// 0-40 % contraction of the shared geometry.
fn force_law(c: &Checker, m: &MuscleSpecToml) -> Result<ForceLaw, ScenarioError> {
    let (geometry, _) = muscle_geometry(c, "muscle", &m.shape())?;
    let force_law = match m.force_law {
        ForceLawName::Sarosi => {
            let s = m.sarosi.as_ref().ok_or_else(|| {
                c.err(
                    "muscle.sarosi",
                    "(missing)",
                    "required for force_law = \"sarosi\"",
                )
            })?;
            for (n, v) in [
                ("a", s.a),
                ("b", s.b),
                ("c", s.c),
                ("d", s.d),
                ("e", s.e),
                ("f", s.f),
            ] {
                if !v.is_finite() {
                    return Err(c.err(format!("muscle.sarosi.{n}"), v, "must be finite"));
                }
            }
            ForceLaw::Sarosi(SarosiCoefficients::from_units(
                [s.a, s.b, s.c, s.d, s.e, s.f],
                s.pressure_unit.pascal(),
                s.contraction_unit.fraction(),
            ))
        }
        ForceLawName::ChouHannaford => ForceLaw::ChouHannaford,
        ForceLawName::TonduLopez => {
            let t = m.tondu_lopez.as_ref().ok_or_else(|| {
                c.err(
                    "muscle.tondu_lopez",
                    "(missing)",
                    "required for force_law = \"tondu-lopez\"",
                )
            })?;
            ForceLaw::TonduLopez(TonduLopezParameters {
                rest_radius: c.positive(
                    "muscle.tondu_lopez.rest_radius_m",
                    t.rest_radius_m,
                    "m",
                )?,
                rest_braid_angle: c
                    .range(
                        "muscle.tondu_lopez.rest_braid_angle_deg",
                        t.rest_braid_angle_deg,
                        (0.0, false),
                        (90.0, false),
                        "deg",
                    )?
                    .to_radians(),
                k: c.positive("muscle.tondu_lopez.k", t.k, "")?,
            })
        }
    };
    // physical consistency: the law must give a finite force over the working range
    for p_bar in [0.0, 1.0, 3.0, 6.0, 10.0] {
        for eps in [0.0, 0.1, 0.2, 0.3, 0.4] {
            let f = force_law.force(&geometry, eps, p_bar * BAR);
            if !f.is_finite() {
                return Err(c.err(
                    "muscle.force_law",
                    format!("{:?}", m.force_law),
                    format!(
                        "its coefficients give a non-finite force ({f}) at {p_bar} bar gauge and {:.0} % contraction; the law must be finite over 0-10 bar and 0-40 %",
                        eps * 100.0
                    ),
                ));
            }
        }
    }
    Ok(force_law)
}

/// Checks `[reproduction]`'s mode-2 openings (mm²).
fn reproduction_openings(c: &Checker, r: &ReproductionSpec) -> Result<(), ScenarioError> {
    for (table, _, o) in r.mode2() {
        for (leaf, v) in [
            ("charge_effective_area_mm2", o.charge_effective_area_mm2),
            (
                "discharge_effective_area_mm2",
                o.discharge_effective_area_mm2,
            ),
        ] {
            c.range(
                &format!("reproduction.{table}.{leaf}"),
                v,
                (0.0, false),
                (100.0, true),
                "mm² (an opening of a flow-control valve)",
            )?;
        }
    }
    Ok(())
}

/// Checks `[valves]`' shared keys and its per-muscle table names; returns the regularisation and
/// the switching delay (s).
fn valve_settings(
    c: &Checker,
    v: &ValvesSpec,
    names: &[String],
) -> Result<(Regularisation, f64), ScenarioError> {
    tables_name_muscles(c, "valves.muscles", v.muscles.keys(), names)?;
    let regularisation = match v.regularisation {
        RegularisationName::Off => Regularisation::Off,
        RegularisationName::Linear => Regularisation::Linear {
            ratio: c.range(
                "valves.regularisation_ratio",
                v.regularisation_ratio,
                (0.5, false),
                (1.0, false),
                "",
            )?,
        },
    };
    let delay = c.range(
        "valves.switching_delay_ms",
        v.switching_delay_ms,
        (0.0, true),
        (1000.0, true),
        "ms",
    )? * 1e-3;
    Ok((regularisation, delay))
}

/// Checks `muscle.force_scale_per_muscle`: each names a muscle and is a factor in (0, 10].
fn force_scales_per_muscle(
    c: &Checker,
    m: &MuscleSpecToml,
    names: &[String],
) -> Result<(), ScenarioError> {
    let per_muscle = &m.force_scale_per_muscle;
    tables_name_muscles(c, "muscle.force_scale_per_muscle", per_muscle.keys(), names)?;
    for (name, factor) in per_muscle {
        let key = format!("muscle.force_scale_per_muscle.{name}");
        c.range(
            &key,
            *factor,
            (0.0, false),
            (10.0, true),
            "(a factor on force_scale)",
        )?;
    }
    Ok(())
}

/// Checks the per-muscle tables and builds the muscles of the layout, one per name in `names`:
/// geometry, force law and scale, valve and moment arms; `scale` = (force scale, muscles per
/// side).
fn muscle_specs(
    c: &Checker,
    spec: &ScenarioSpec,
    names: &[String],
    joints: &[(String, Joint)],
    force_law: ForceLaw,
    scale: (f64, f64),
) -> Result<Vec<MuscleSpec>, ScenarioError> {
    let (force_scale, count) = scale;
    let (m, v, plant) = (&spec.muscle, &spec.valves, &spec.plant);
    let shared = v.shared();
    let mut muscles = Vec::new();
    let shapes = muscle_geometries(c, m, names)?;
    for ((name, dirs), (geometry, mount)) in
        layout(plant.structure, &plant.dofs).into_iter().zip(shapes)
    {
        let valve = flow_laws(
            c,
            v.law,
            &shared,
            v.muscles.get(&name),
            "valves",
            &format!("valves.muscles.{name}"),
        )?;
        let mut arms = [0.0; MAX_DOF];
        for (k, (_, j)) in joints.iter().enumerate() {
            arms[k] = dirs[k] * j.radius;
        }
        let scale = force_scale * m.force_scale_per_muscle.get(&name).copied().unwrap_or(1.0);
        muscles.push(MuscleSpec {
            name,
            geometry,
            force_law,
            force_scale: scale,
            mount_contraction: mount,
            arms,
            count,
            valve,
        });
    }
    Ok(muscles)
}

/// Checks `[initial]`: the state at t = 0 (pressures in bar abs, angles in degrees).
fn initial_state(
    c: &Checker,
    init: &InitialSpec,
    plant: &PlantSpec,
    names: &[String],
    model: &Model,
) -> Result<[f64; MAX_STATE], ScenarioError> {
    let p0 = c.range(
        "initial.pressure_bar_abs",
        init.pressure_bar_abs,
        (0.0, false),
        (100.0, true),
        "bar abs (a pressure below vacuum is impossible)",
    )?;
    let mut pressures = vec![p0 * BAR; names.len()];
    for (name, p) in &init.pressures_bar_abs {
        let key = format!("initial.pressures_bar_abs.{name}");
        let i = names.iter().position(|n| n == name).ok_or_else(|| {
            c.err(
                &key,
                p,
                format!("names no muscle of the plant: {}", names.join(", ")),
            )
        })?;
        pressures[i] = c.range(
            &key,
            *p,
            (0.0, false),
            (100.0, true),
            "bar abs (a pressure below vacuum is impossible)",
        )? * BAR;
    }
    let mut angles = vec![0.0; plant.dofs.len()];
    for (name, a) in &init.angles_deg {
        let key = format!("initial.angles_deg.{name}");
        let k = plant.dofs.iter().position(|d| d == name).ok_or_else(|| {
            c.err(
                &key,
                a,
                format!("names no DOF of the plant: {}", plant.dofs.join(", ")),
            )
        })?;
        angles[k] = c
            .range(&key, *a, (-90.0, false), (90.0, false), "deg")?
            .to_radians();
    }
    reachable_angles(c, init, model, &angles)?;
    Ok(model.state(&angles, &pressures))
}

/// Refuses initial angles that no muscle can take: one stretched beyond its thread length B
/// (Eq. 7's braid would be straight) or contracted beyond B / sqrt(3) (the braid's 54.7 degrees,
/// where a McKibben muscle stops pulling). The message names the angle key and the reachable
/// range of that DOF with the others as given.
fn reachable_angles(
    c: &Checker,
    init: &InitialSpec,
    model: &Model,
    angles: &[f64],
) -> Result<(), ScenarioError> {
    for m in model.muscles() {
        let g = &m.geometry;
        let mount = g.length(m.mount_contraction);
        let length = mount - m.arms.iter().zip(angles).map(|(a, t)| a * t).sum::<f64>();
        let shortest = g.thread_length / 3f64.sqrt();
        if length > shortest && length < g.thread_length {
            continue;
        }
        // the DOF with the largest share of the excursion names the key
        let k = (0..angles.len())
            .max_by(|&a, &b| {
                (m.arms[a] * angles[a])
                    .abs()
                    .total_cmp(&(m.arms[b] * angles[b]).abs())
            })
            .unwrap_or(0);
        let dof = &model.dof_names()[k];
        let key = format!("initial.angles_deg.{dof}");
        let value = init.angles_deg.get(dof).copied().unwrap_or(0.0);
        let what = if length >= g.thread_length {
            format!(
                "stretches {} to {length:.4} m, beyond its thread length {:.4} m",
                m.name, g.thread_length
            )
        } else {
            format!(
                "contracts {} to {length:.4} m, below {shortest:.4} m (its braid at 54.7 degrees)",
                m.name
            )
        };
        let (lo, hi) = angle_reach(model, angles, k);
        return Err(c.err(
            key,
            value,
            format!(
                "{what}: the muscles take {dof} from {:.2} to {:.2} degrees (the other angles as given)",
                lo.to_degrees(),
                hi.to_degrees()
            ),
        ));
    }
    Ok(())
}

/// The open interval of DOF `k`'s angle (rad) in which every muscle's length stays between
/// B / sqrt(3) and B, the other DOFs at `angles`.
fn angle_reach(model: &Model, angles: &[f64], k: usize) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for m in model.muscles() {
        let a = m.arms[k];
        if a == 0.0 {
            continue;
        }
        let g = &m.geometry;
        let others: f64 = (0..angles.len())
            .filter(|&j| j != k)
            .map(|j| m.arms[j] * angles[j])
            .sum();
        let base = g.length(m.mount_contraction) - others;
        // shortest < base - a θ < B
        let (t1, t2) = (
            (base - g.thread_length) / a,
            (base - g.thread_length / 3f64.sqrt()) / a,
        );
        lo = lo.max(t1.min(t2));
        hi = hi.min(t1.max(t2));
    }
    (lo, hi)
}

/// A schedule error at `key`.
fn schedule_err(c: &Checker, key: &str, e: pamexo_sim::ScheduleError) -> ScenarioError {
    c.err(key, "-", e.to_string())
}

/// Checks `[schedule]` and builds it, delayed by the valves' switching `delay` (s).
fn schedule(
    c: &Checker,
    spec: &ScheduleSpec,
    names: &[String],
    delay: f64,
) -> Result<Schedule, ScenarioError> {
    let mut schedule = match spec {
        ScheduleSpec::Mode1 {
            active,
            actuation_time_s,
            hold_time_s,
        } => mode1_schedule(c, active, (*actuation_time_s, *hold_time_s), names)?,
        ScheduleSpec::Mode2 {
            first,
            second,
            frequency_hz,
            cycles,
        } => mode2_schedule(c, (first, second), *frequency_hz, *cycles, names)?,
        ScheduleSpec::Timeline { entries } => timeline_schedule(c, entries, names)?,
        ScheduleSpec::Blocked {} => Schedule::all_blocked(),
    };
    if delay > 0.0 {
        let shifted = schedule
            .switches()
            .iter()
            .map(|s| Switch {
                time: s.time + delay,
                states: s.states,
            })
            .collect();
        schedule =
            Schedule::new(shifted).map_err(|e| schedule_err(c, "valves.switching_delay_ms", e))?;
    }
    Ok(schedule)
}

/// Checks a mode-1 schedule (`docs/model.md`, Operation modes) and builds it: the `active`
/// muscles exhaust, block and charge again; `times` = (actuation, hold), s.
fn mode1_schedule(
    c: &Checker,
    active: &[String],
    times: (f64, f64),
    names: &[String],
) -> Result<Schedule, ScenarioError> {
    let (actuation_time_s, hold_time_s) = times;
    let idx = muscle_indices(c, "schedule.active", active, names)?;
    if idx.is_empty() {
        return Err(c.err("schedule.active", "[]", "must name at least one muscle"));
    }
    let ta = c.time("schedule.actuation_time_s", actuation_time_s, false, 3600.0)?;
    let th = c.time("schedule.hold_time_s", hold_time_s, true, 3600.0)?;
    Schedule::mode1(&idx, ta, th).map_err(|e| schedule_err(c, "schedule", e))
}

/// Checks a mode-2 schedule (`docs/model.md`, Operation modes) and builds it: the two `groups`
/// swap charging and exhausting at `frequency_hz` for `cycles` periods.
fn mode2_schedule(
    c: &Checker,
    groups: (&[String], &[String]),
    frequency_hz: f64,
    cycles: u32,
    names: &[String],
) -> Result<Schedule, ScenarioError> {
    let (first, second) = groups;
    let a = muscle_indices(c, "schedule.first", first, names)?;
    let b = muscle_indices(c, "schedule.second", second, names)?;
    for (key, group) in [("schedule.first", &a), ("schedule.second", &b)] {
        if group.is_empty() {
            return Err(c.err(
                key,
                "[]",
                "must name at least one muscle (mode 2 swaps two groups)",
            ));
        }
    }
    if let Some(x) = a.iter().find(|i| b.contains(i)) {
        return Err(c.err(
            "schedule.second",
            format!("{:?}", names[*x]),
            "a muscle cannot be in both groups",
        ));
    }
    let f = c.range(
        "schedule.frequency_hz",
        frequency_hz,
        (0.0, false),
        (1000.0, true),
        "Hz",
    )?;
    if cycles == 0 || cycles > 100_000 {
        return Err(c.err("schedule.cycles", cycles, "must lie in [1, 100000]"));
    }
    let lasts = f64::from(cycles) / f;
    if lasts > MAX_RUN_S {
        return Err(c.err(
            "schedule.frequency_hz",
            readable(frequency_hz),
            format!("gives {cycles} cycles lasting {lasts:.3e} s; at most {MAX_RUN_S:e} s are allowed: a frequency of at least {:.3e} Hz", f64::from(cycles) / MAX_RUN_S),
        ));
    }
    Schedule::mode2(&a, &b, f, cycles).map_err(|e| schedule_err(c, "schedule", e))
}

/// Checks a timeline schedule and builds it: each entry's valve states hold from its time on.
fn timeline_schedule(
    c: &Checker,
    entries: &[TimelineEntry],
    names: &[String],
) -> Result<Schedule, ScenarioError> {
    let mut states = [ValveState::Block; MAX_MUSCLES];
    let mut switches = Vec::with_capacity(entries.len());
    let mut previous = 0.0;
    for (j, entry) in entries.iter().enumerate() {
        let key = format!("schedule.entries[{j}].time_s");
        let t = c.time(&key, entry.time_s, true, MAX_RUN_S)?;
        if t < previous {
            return Err(c.err(
                key,
                t,
                format!("must not go backwards: the previous entry is at {previous} s"),
            ));
        }
        previous = t;
        for (name, s) in &entry.valves {
            let i = names.iter().position(|n| n == name).ok_or_else(|| {
                c.err(
                    format!("schedule.entries[{j}].valves.{name}"),
                    format!("{s:?}").to_lowercase(),
                    format!("names no muscle of the plant: {}", names.join(", ")),
                )
            })?;
            states[i] = match s {
                ValveStateName::Charge => ValveState::Charge,
                ValveStateName::Block => ValveState::Block,
                ValveStateName::Exhaust => ValveState::Exhaust,
            };
        }
        switches.push(Switch { time: t, states });
    }
    Schedule::new(switches).map_err(|e| schedule_err(c, "schedule.entries", e))
}

/// Checks `[simulation]`: the run's end and output interval (s).
fn output_grid(
    c: &Checker,
    sim: &SimulationSpec,
    schedule: &Schedule,
) -> Result<(f64, f64), ScenarioError> {
    let settle = c.time(
        "simulation.settle_time_s",
        sim.settle_time_s,
        true,
        MAX_RUN_S,
    )?;
    let end_time = match sim.end_time_s {
        Some(t) => c.time("simulation.end_time_s", t, false, MAX_RUN_S)?,
        None => {
            let t = schedule.last_switch_time() + settle;
            if t <= 0.0 {
                return Err(c.err("simulation.settle_time_s", settle, "must be > 0 when the schedule has no switch after t = 0 and no end_time_s is given"));
            }
            t
        }
    };
    let output_interval = c.range(
        "simulation.output_interval_ms",
        sim.output_interval_ms,
        (0.0, false),
        (end_time * 1e3, true),
        "ms (at most the run's length)",
    )? * 1e-3;
    let rows = end_time / output_interval;
    if rows > MAX_OUTPUT_ROWS {
        return Err(c.err(
            "simulation.output_interval_ms",
            readable(sim.output_interval_ms),
            format!(
                "gives {rows:.3e} output rows over {end_time} s; at most {MAX_OUTPUT_ROWS:.0e} are allowed (about 600 MB of CSV): choose a larger interval"
            ),
        ));
    }
    Ok((end_time, output_interval))
}

/// Checks `[solver]` for a run of `end_time` s.
fn solver_options(
    c: &Checker,
    s: &SolverSpec,
    end_time: f64,
) -> Result<SolverOptions, ScenarioError> {
    let method = match s.method {
        MethodName::Dopri5 => Method::Dopri5,
        MethodName::Rodas4 => Method::Rodas4,
        MethodName::Auto => Method::Auto,
        MethodName::Rk4 => {
            let step = c.range(
                "solver.fixed_step_ms",
                s.fixed_step_ms,
                (0.0, false),
                (1000.0, true),
                "ms",
            )? * 1e-3;
            let steps = end_time / step;
            if steps > MAX_FIXED_STEPS {
                return Err(c.err(
                    "solver.fixed_step_ms",
                    readable(s.fixed_step_ms),
                    format!(
                        "gives {steps:.3e} steps over {end_time} s; at most {MAX_FIXED_STEPS:.0e} are allowed: choose a larger step"
                    ),
                ));
            }
            Method::Rk4 { step }
        }
    };
    c.note("solver.max_steps", 1.0, f64::INFINITY);
    Ok(SolverOptions {
        method,
        rtol: c.range("solver.rtol", s.rtol, (1e-14, true), (0.1, true), "")?,
        atol_angle: c.positive("solver.atol_angle_rad", s.atol_angle_rad, "rad")?,
        atol_rate: c.positive("solver.atol_rate_rad_per_s", s.atol_rate_rad_per_s, "rad/s")?,
        atol_pressure: c.positive("solver.atol_pressure_pa", s.atol_pressure_pa, "Pa")?,
        max_step: match s.max_step_ms {
            Some(h) => c.positive("solver.max_step_ms", h, "ms")? * 1e-3,
            None => f64::INFINITY,
        },
        max_steps: if s.max_steps == 0 {
            return Err(c.err("solver.max_steps", 0, "must be >= 1"));
        } else {
            s.max_steps
        },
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

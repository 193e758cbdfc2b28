//! The FMU's variables, derived from one scenario the same way at export and at run time, so
//! the value references of the model description and of the binary agree by construction.
//!
//! - Outputs (Real, continuous): per DOF `theta_<dof>` (rad), `omega_<dof>` (rad/s),
//!   `torque_<dof>` (N.m, Eq. 8); per muscle `p_<muscle>` (Pa abs, Eqs. 5-6) and
//!   `force_<muscle>` (N, Eq. 3).
//! - Inputs (Integer, discrete): per muscle `valve_<muscle>`, the 5/3 valve's state: +1 charge,
//!   0 block, -1 exhaust (the code of traces); start: the scenario's schedule at t = 0.
//! - Parameters (fixed): every numeric key of the scenario's plant, environment, chamber,
//!   muscles, valves, initial state and solver, by its key path (`joints.fe.inertia_kg_m2`);
//!   Real, or Integer for whole-number keys. The schedule (replaced by the inputs), the output
//!   grid, the reproduction targets and the session's safety valves are not parameters.

use pamexo_scenario::spec::ScenarioSpec;
use pamexo_scenario::Scenario;

/// First value reference of each group.
pub const OUTPUT_VR: u32 = 1;
/// First input value reference.
pub const INPUT_VR: u32 = 1001;
/// First parameter value reference.
pub const PARAMETER_VR: u32 = 2001;

/// The top-level tables whose numeric keys are parameters.
pub const PARAMETER_TABLES: [&str; 9] = [
    "environment",
    "chamber",
    "plant",
    "joints",
    "passive",
    "muscle",
    "valves",
    "initial",
    "solver",
];

/// What an output reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// Angle of a DOF, rad.
    Angle(usize),
    /// Rate of a DOF, rad/s.
    Rate(usize),
    /// Muscle torque on a DOF, N·m.
    Torque(usize),
    /// Pressure of a muscle, Pa abs.
    Pressure(usize),
    /// Tensile force of a muscle, N.
    Force(usize),
}

/// What a variable is.
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    /// An output.
    Output(Output),
    /// The valve command of a muscle.
    Input(usize),
    /// A Real parameter: a scenario key.
    Real(String),
    /// An Integer parameter: a scenario key.
    Integer(String),
}

/// One variable of the model description.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Name.
    pub name: String,
    /// Value reference.
    pub vr: u32,
    /// What it is.
    pub kind: Kind,
    /// Start value (inputs and parameters).
    pub start: Option<String>,
    /// Unit: a name of [`UNITS`] (outputs in SI; parameters in their key's own unit).
    pub unit: Option<&'static str>,
    /// Least and largest value a parameter may take: the scenario's own checks ([`bounds`]).
    pub range: (Option<f64>, Option<f64>),
    /// Description.
    pub description: String,
}

/// Every variable of `scenario`'s FMU, in model-description order.
pub fn variables(scenario: &Scenario) -> Result<Vec<Variable>, String> {
    let m = &scenario.simulation.model;
    let mut out = Vec::new();
    let mut vr = OUTPUT_VR;
    let mut push = |out: &mut Vec<Variable>, name: String, o: Output, unit, description: String| {
        out.push(Variable {
            name,
            vr,
            kind: Kind::Output(o),
            start: None,
            unit: Some(unit),
            range: (None, None),
            description,
        });
        vr += 1;
    };
    for (k, d) in m.dof_names().iter().enumerate() {
        push(
            &mut out,
            format!("theta_{d}"),
            Output::Angle(k),
            "rad",
            format!("angle of {d} (+: extension / ulnar)"),
        );
        push(
            &mut out,
            format!("omega_{d}"),
            Output::Rate(k),
            "rad/s",
            format!("angular rate of {d}"),
        );
        push(
            &mut out,
            format!("torque_{d}"),
            Output::Torque(k),
            "N.m",
            format!("muscle torque on {d} (Eq. 8)"),
        );
    }
    for (i, mu) in m.muscles().iter().enumerate() {
        push(
            &mut out,
            format!("p_{}", mu.name),
            Output::Pressure(i),
            "Pa",
            format!("pressure of {} (absolute)", mu.name),
        );
        push(
            &mut out,
            format!("force_{}", mu.name),
            Output::Force(i),
            "N",
            format!("tensile force of {} (Eq. 3)", mu.name),
        );
    }
    let initial = scenario.simulation.schedule.states_at(0.0);
    for (i, mu) in m.muscles().iter().enumerate() {
        out.push(Variable {
            name: format!("valve_{}", mu.name),
            vr: INPUT_VR + i as u32,
            kind: Kind::Input(i),
            start: Some(initial[i].code().to_string()),
            unit: None,
            range: (Some(-1.0), Some(1.0)),
            description: format!("5/3 valve of {}: +1 charge, 0 block, -1 exhaust", mu.name),
        });
    }
    let mut vr = PARAMETER_VR;
    let checked = bounds(&scenario.spec)?;
    for (key, value) in parameters(&scenario.spec)? {
        let (kind, start) = match value {
            toml::Value::Integer(i) => (Kind::Integer(key.clone()), i.to_string()),
            toml::Value::Float(f) => (Kind::Real(key.clone()), format!("{f:e}")),
            _ => continue,
        };
        let range = checked
            .iter()
            .find(|b| b.key == key)
            .map_or((None, None), |b| {
                let finite = |v: f64| v.is_finite().then_some(v);
                (finite(b.min), finite(b.max))
            });
        out.push(Variable {
            unit: unit_of(&key),
            name: key.clone(),
            vr,
            kind,
            start: Some(start),
            range,
            description: format!("scenario key {key}"),
        });
        vr += 1;
    }
    Ok(out)
}

/// The range of every key that the scenario's compilation checks (`pamexo_scenario`'s
/// `key_bounds`): the min and max an FMU declares.
pub fn bounds(spec: &ScenarioSpec) -> Result<Vec<pamexo_scenario::compile::KeyBound>, String> {
    pamexo_scenario::compile::key_bounds(spec.clone(), "fmu")
        .map(|(_, b)| b)
        .map_err(|e| e.to_string())
}

/// The units of the FMU: (name, the exponents of its SI base units as FMI attributes, factor
/// to SI), by the suffix of a key's last name that carries it (longest suffixes first).
pub const UNITS: [(&str, &str, &str, f64); 23] = [
    (
        "_n_m_s_per_rad",
        "N.m.s/rad",
        "kg=\"1\" m=\"2\" s=\"-1\" rad=\"-1\"",
        1.0,
    ),
    (
        "_n_m_per_rad",
        "N.m/rad",
        "kg=\"1\" m=\"2\" s=\"-2\" rad=\"-1\"",
        1.0,
    ),
    ("_rad_per_s", "rad/s", "s=\"-1\" rad=\"1\"", 1.0),
    ("_j_per_kg_k", "J/(kg.K)", "m=\"2\" s=\"-2\" K=\"-1\"", 1.0),
    (
        "_l_per_s_bar",
        "L/(s.bar)",
        "kg=\"-1\" m=\"4\" s=\"1\"",
        1e-8,
    ),
    ("_kg_m2", "kg.m2", "kg=\"1\" m=\"2\"", 1.0),
    ("_bar_abs", "bar", "kg=\"1\" m=\"-1\" s=\"-2\"", 1e5),
    ("_mbar", "mbar", "kg=\"1\" m=\"-1\" s=\"-2\"", 100.0),
    ("_bar", "bar", "kg=\"1\" m=\"-1\" s=\"-2\"", 1e5),
    ("_pa", "Pa", "kg=\"1\" m=\"-1\" s=\"-2\"", 1.0),
    ("_n_m", "N.m", "kg=\"1\" m=\"2\" s=\"-2\"", 1.0),
    ("_mm2", "mm2", "m=\"2\"", 1e-6),
    ("_ml", "mL", "m=\"3\"", 1e-6),
    ("_mm", "mm", "m=\"1\"", 1e-3),
    ("_m", "m", "m=\"1\"", 1.0),
    ("_deg", "deg", "rad=\"1\"", std::f64::consts::PI / 180.0),
    ("_rad", "rad", "rad=\"1\"", 1.0),
    ("_ms", "ms", "s=\"1\"", 1e-3),
    ("_s", "s", "s=\"1\"", 1.0),
    ("_hz", "Hz", "s=\"-1\"", 1.0),
    ("_k", "K", "K=\"1\"", 1.0),
    ("_percent", "%", "", 0.01),
    ("_n", "N", "kg=\"1\" m=\"1\" s=\"-2\"", 1.0),
];

/// The unit of a scenario key, from its last name's suffix, or that of the table it is a
/// name in (`initial.pressures_bar_abs.fe_ext`); `None` for a pure number.
pub fn unit_of(key: &str) -> Option<&'static str> {
    let names: Vec<&str> = key
        .split('.')
        .map(|n| n.split('[').next().unwrap_or(n))
        .collect();
    names.iter().rev().take(2).find_map(|name| {
        UNITS
            .iter()
            .find(|(suffix, ..)| name.ends_with(suffix))
            .map(|u| u.1)
    })
}

/// The numeric keys of the parameter tables, with their values, in key order.
pub fn parameters(spec: &ScenarioSpec) -> Result<Vec<(String, toml::Value)>, String> {
    let root = toml::Value::try_from(spec)
        .map_err(|e| format!("the scenario cannot be written as TOML: {e}"))?;
    let mut out = Vec::new();
    if let toml::Value::Table(t) = &root {
        for table in PARAMETER_TABLES {
            if let Some(v) = t.get(table) {
                leaves(table, v, &mut out);
            }
        }
    }
    Ok(out)
}

fn leaves(path: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Integer(_) | toml::Value::Float(_) => out.push((path.to_string(), v.clone())),
        toml::Value::Table(t) => {
            for (k, x) in t {
                if is_identifier(k) {
                    leaves(&format!("{path}.{k}"), x, out);
                }
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                leaves(&format!("{path}[{i}]"), x, out);
            }
        }
        _ => {}
    }
}

/// A name the structured naming convention of FMI 2.0 accepts unquoted.
fn is_identifier(k: &str) -> bool {
    let mut c = k.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}

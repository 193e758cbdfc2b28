//! Patient profiles (TOML): the wrist's stiffness and damping per DOF (Eq. 11), the permitted
//! range of motion per direction, the torque limit, the largest muscle pressure and angular
//! speed, and the valves' safe state. Example profiles ship compiled in (`passive`, `stiff`,
//! `healthy`, in `profiles/`).

use crate::error::{parse_toml, read_arg, Check, TherapyError};
use pamexo_model::{PassiveWrist, ValveState};
use pamexo_scenario::spec::PassiveSpec;
use serde::Deserialize;

const PASSIVE: &str = include_str!("../profiles/passive.toml");
const STIFF: &str = include_str!("../profiles/stiff.toml");
const HEALTHY: &str = include_str!("../profiles/healthy.toml");

/// Names of the built-in profiles.
pub const BUILTIN: [&str; 3] = ["passive", "stiff", "healthy"];

/// The text of a built-in profile.
pub fn builtin(name: &str) -> Option<&'static str> {
    match name {
        "passive" => Some(PASSIVE),
        "stiff" => Some(STIFF),
        "healthy" => Some(HEALTHY),
        _ => None,
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    patient: PatientSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PatientSpec {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default = "four")]
    torque_limit_n_m: f64,
    max_pressure_bar_abs: f64,
    max_speed_deg_per_s: f64,
    #[serde(default = "exhaust")]
    safe_state: SafeName,
    fe: WristSpec,
    ru: WristSpec,
    range_deg: RangeSpec,
    #[serde(default)]
    passive: Option<PassiveSpec>,
}

fn four() -> f64 {
    4.0
}
fn exhaust() -> SafeName {
    SafeName::Exhaust
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum SafeName {
    Exhaust,
    Block,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WristSpec {
    wrist_stiffness_n_m_per_rad: f64,
    wrist_damping_n_m_s_per_rad: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeSpec {
    flexion: f64,
    extension: f64,
    radial: f64,
    ulnar: f64,
}

/// The wrist of one DOF (Eq. 11 terms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrist {
    /// k_j, N·m/rad.
    pub stiffness: f64,
    /// B_j, N·m·s/rad.
    pub damping: f64,
}

/// A checked profile, SI inside.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Torque limit, N·m.
    pub torque_limit: f64,
    /// Largest muscle pressure, Pa abs.
    pub max_pressure: f64,
    /// Largest angular speed, rad/s.
    pub max_speed: f64,
    /// State every valve takes on a fault.
    pub safe_state: ValveState,
    /// Wrist of flexion/extension, radial/ulnar.
    pub wrist: [Wrist; 2],
    /// Permitted angles per DOF (min, max), rad: fe (-flexion, +extension), ru (-radial, +ulnar).
    pub range: [(f64, f64); 2],
    /// The passive wrist over both angles (`[patient.passive]`, the keys of a scenario's
    /// `[passive]`), if the profile has one; its `wrist` stiffness is then 0.
    pub passive: Option<Passive>,
}

impl Profile {
    /// What differs between this profile and `now` (the same patient's profile as it is now),
    /// in words with both values and the unit: the limits, the range, the safe state, the wrist.
    /// Empty when they agree.
    pub fn changes_to(&self, now: &Profile) -> Vec<String> {
        let mut out = Vec::new();
        let mut num = |what: &str, a: f64, b: f64, unit: &str| {
            if (a - b).abs() > 1e-9 * a.abs().max(b.abs()).max(1.0) {
                out.push(format!("{what} {a:.2} -> {b:.2} {unit}"));
            }
        };
        num("torque limit", self.torque_limit, now.torque_limit, "N m");
        num(
            "largest pressure",
            self.max_pressure / 1e5,
            now.max_pressure / 1e5,
            "bar abs",
        );
        num(
            "speed limit",
            self.max_speed.to_degrees(),
            now.max_speed.to_degrees(),
            "deg/s",
        );
        let ends = [
            ("flexion", -self.range[0].0, -now.range[0].0),
            ("extension", self.range[0].1, now.range[0].1),
            ("radial deviation", -self.range[1].0, -now.range[1].0),
            ("ulnar deviation", self.range[1].1, now.range[1].1),
        ];
        for (what, a, b) in ends {
            num(what, a.to_degrees(), b.to_degrees(), "deg");
        }
        for (k, dof) in ["fe", "ru"].iter().enumerate() {
            let (a, b) = (self.wrist[k], now.wrist[k]);
            num(
                &format!("{dof} wrist stiffness"),
                a.stiffness,
                b.stiffness,
                "N m/rad",
            );
            num(
                &format!("{dof} wrist damping"),
                a.damping,
                b.damping,
                "N m s/rad",
            );
        }
        if self.safe_state != now.safe_state {
            out.push(format!(
                "safe state {} -> {}",
                self.safe_state.name(),
                now.safe_state.name()
            ));
        }
        if self.passive != now.passive {
            out.push("the passive wrist over both angles".into());
        }
        out
    }
}

/// A profile's passive wrist: the table as written (for the plant's scenario) and as fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct Passive {
    /// `[patient.passive]` as written.
    pub spec: PassiveSpec,
    /// The wrist it fits (`pamexo_model::passive`).
    pub wrist: PassiveWrist,
}

impl Profile {
    /// Parses and checks a profile; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, TherapyError> {
        let f: File = parse_toml(text, origin)?;
        let p = f.patient;
        let c = Check { origin };
        let wrist = |dof: &str, w: &WristSpec| -> Result<Wrist, TherapyError> {
            Ok(Wrist {
                stiffness: c.range(
                    &format!("patient.{dof}.wrist_stiffness_n_m_per_rad"),
                    w.wrist_stiffness_n_m_per_rad,
                    0.0,
                    true,
                    100.0,
                    "N m/rad",
                )?,
                damping: c.range(
                    &format!("patient.{dof}.wrist_damping_n_m_s_per_rad"),
                    w.wrist_damping_n_m_s_per_rad,
                    0.0,
                    true,
                    10.0,
                    "N m s/rad",
                )?,
            })
        };
        let r = &p.range_deg;
        let deg = |key: &str, v: f64, max: f64| {
            c.range(
                &format!("patient.range_deg.{key}"),
                v,
                0.0,
                false,
                max,
                "degrees (the normal range: flexion 80, extension 70, radial 20, ulnar 30)",
            )
            .map(f64::to_radians)
        };
        Ok(Profile {
            name: p.name,
            description: p.description,
            torque_limit: c.range(
                "patient.torque_limit_n_m",
                p.torque_limit_n_m,
                0.0,
                false,
                4.0,
                "N m (the paper's limit for wrist patients is 4 N m)",
            )?,
            max_pressure: c.range(
                "patient.max_pressure_bar_abs",
                p.max_pressure_bar_abs,
                1.0,
                false,
                8.0,
                "bar abs (above the atmosphere, at most the device's 8 bar)",
            )? * 1e5,
            max_speed: c
                .range(
                    "patient.max_speed_deg_per_s",
                    p.max_speed_deg_per_s,
                    0.0,
                    false,
                    500.0,
                    "deg/s",
                )?
                .to_radians(),
            safe_state: match p.safe_state {
                SafeName::Exhaust => ValveState::Exhaust,
                SafeName::Block => ValveState::Block,
            },
            passive: passive(&c, p.passive, [&p.fe, &p.ru])?,
            wrist: [wrist("fe", &p.fe)?, wrist("ru", &p.ru)?],
            range: [
                (
                    -deg("flexion", r.flexion, 90.0)?,
                    deg("extension", r.extension, 90.0)?,
                ),
                (
                    -deg("radial", r.radial, 45.0)?,
                    deg("ulnar", r.ulnar, 45.0)?,
                ),
            ],
        })
    }

    /// The passive elastic moment that resists holding DOF `dof` (0 fe, 1 ru) at `angle` (rad)
    /// with the other DOF at neutral, N·m, as a magnitude: Eq. (11)'s k_j |θ| plus the passive
    /// wrist's.
    pub fn elastic_moment(&self, dof: usize, angle: f64) -> f64 {
        let mut at = [0.0; 2];
        at[dof] = angle;
        self.elastic_moments(at[0], at[1])[dof].abs()
    }

    /// The elastic moment `[M_fe, M_ru]` (N·m, signed: it pulls towards neutral) at angles
    /// `fe`, `ru` (rad): Eq. (11)'s −k_j θ plus the passive wrist's.
    pub fn elastic_moments(&self, fe: f64, ru: f64) -> [f64; 2] {
        let passive = self
            .passive
            .as_ref()
            .map_or([0.0; 2], |p| p.wrist.moment(fe, ru));
        [
            passive[0] - self.wrist[0].stiffness * fe,
            passive[1] - self.wrist[1].stiffness * ru,
        ]
    }

    /// The least stiffness of the wrist on DOF `dof`, N·m/rad: Eq. (11)'s k_j, or the passive
    /// wrist's least stiffness over both DOFs ([`PassiveWrist::least_stiffness`]).
    pub fn least_stiffness(&self, dof: usize) -> f64 {
        self.wrist[dof].stiffness
            + self
                .passive
                .as_ref()
                .map_or(0.0, |p| p.wrist.least_stiffness())
    }

    /// Loads a profile from a file path or a built-in name.
    pub fn load(arg: &str) -> Result<Self, TherapyError> {
        let (text, origin, _) = read_arg(
            arg,
            builtin,
            &format!("a built-in profile: {}", BUILTIN.join(", ")),
        )?;
        Profile::parse(&text, &origin)
    }
}

/// Scenario `text` with the patient's wrist of `profile`: Eq. (11)'s k_j and B_j of both DOFs
/// (`joints.<dof>.*`), and the passive wrist as the `[passive]` table when the profile has one
/// (`text` must then have none). The plant of plans and sessions is built this way, and
/// Python's `Scenario.with_patient`.
pub fn patient_scenario(text: &str, profile: &Profile) -> Result<String, String> {
    let mut text = text.to_string();
    let spec: pamexo_scenario::spec::ScenarioSpec =
        toml::from_str(&text).map_err(|e| format!("the scenario: {}", e.message()))?;
    for (k, d) in [("fe", 0), ("ru", 1)] {
        if !spec.joints.contains_key(k) {
            continue;
        }
        text = pamexo_scenario::set_value(
            &text,
            &format!("joints.{k}.wrist_stiffness_n_m_per_rad"),
            profile.wrist[d].stiffness,
            Some("patient profile"),
        )?;
        text = pamexo_scenario::set_value(
            &text,
            &format!("joints.{k}.wrist_damping_n_m_s_per_rad"),
            profile.wrist[d].damping,
            Some("patient profile"),
        )?;
    }
    let Some(passive) = &profile.passive else {
        return Ok(text);
    };
    #[derive(serde::Serialize)]
    struct Table<'a> {
        passive: &'a PassiveSpec,
    }
    if spec.passive.is_active() || text.lines().any(|l| l.trim_start().starts_with("[passive")) {
        return Err(
            "the scenario already has a [passive] table; the patient's would replace it".into(),
        );
    }
    let table = toml::to_string(&Table {
        passive: &passive.spec,
    })
    .map_err(|e| format!("the patient's passive wrist cannot be written: {e}"))?;
    Ok(format!(
        "{text}\n# patient profile {}: the passive wrist\n{table}",
        profile.name
    ))
}

/// `[patient.passive]`, checked and fitted as a scenario's `[passive]`; Eq. (11)'s stiffness of
/// each DOF must then be 0, so that no spring counts twice.
fn passive(
    c: &Check,
    spec: Option<PassiveSpec>,
    wrists: [&WristSpec; 2],
) -> Result<Option<Passive>, TherapyError> {
    let Some(spec) = spec else {
        return Ok(None);
    };
    let wrist = pamexo_scenario::compile::passive_wrist(&spec, c.origin, "patient.passive")
        .map_err(TherapyError::Input)?;
    for (dof, w) in ["fe", "ru"].iter().zip(wrists) {
        if w.wrist_stiffness_n_m_per_rad != 0.0 {
            return Err(c.err(
                &format!("patient.{dof}.wrist_stiffness_n_m_per_rad"),
                w.wrist_stiffness_n_m_per_rad,
                "must be 0 in a profile with [patient.passive] (the spring would count twice)",
            ));
        }
    }
    Ok(Some(Passive { spec, wrist }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_profiles_parse() {
        for n in BUILTIN {
            let p = Profile::parse(builtin(n).unwrap(), n).unwrap();
            assert_eq!(p.name, n);
            assert!(p.torque_limit <= 4.0);
        }
    }

    #[test]
    fn the_healthy_patient_reaches_the_plant_and_a_linear_one_does_not() {
        let base = pamexo_scenario::presets::base();
        let healthy = Profile::parse(HEALTHY, "healthy").unwrap();
        let text = patient_scenario(base, &healthy).unwrap();
        let s = pamexo_scenario::parse(&text, "plant").unwrap();
        let w = s
            .simulation
            .model
            .passive()
            .expect("the healthy patient's passive wrist");
        assert_eq!(w, &healthy.passive.as_ref().unwrap().wrist);
        assert_eq!(s.simulation.model.joints()[0].wrist_stiffness, 0.0);
        // a second one is refused, not stacked
        assert!(patient_scenario(&text, &healthy)
            .unwrap_err()
            .contains("[passive]"));
        let linear = Profile::parse(PASSIVE, "passive").unwrap();
        let s = pamexo_scenario::parse(&patient_scenario(base, &linear).unwrap(), "p").unwrap();
        assert!(s.simulation.model.passive().is_none());
        assert_eq!(s.simulation.model.joints()[0].wrist_stiffness, 3.0);
        // the elastic moment the planner quotes: 1.2 N m at 90 degrees of extension
        assert!((healthy.elastic_moment(0, 90f64.to_radians()) - 1.2).abs() < 1e-12);
        assert!((linear.elastic_moment(0, -0.1) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn a_passive_wrist_with_a_linear_spring_is_refused_with_its_key() {
        let t = HEALTHY.replacen(
            "wrist_stiffness_n_m_per_rad = 0.0",
            "wrist_stiffness_n_m_per_rad = 3.0",
            1,
        );
        let e = Profile::parse(&t, "h.toml").unwrap_err().to_string();
        assert!(
            e.contains("patient.fe.wrist_stiffness_n_m_per_rad") && e.contains("twice"),
            "{e}"
        );
        let t = HEALTHY.replace("moment_n_m = 1.2", "moment_n_m = 0.1");
        let e = Profile::parse(&t, "h.toml").unwrap_err().to_string();
        assert!(
            e.contains("h.toml: patient.passive.extension.moment_n_m = 0.1"),
            "{e}"
        );
    }

    #[test]
    fn bad_values_name_the_key_and_range() {
        let t = PASSIVE.replace("torque_limit_n_m = 4.0 ", "torque_limit_n_m = 9.0 ");
        let e = Profile::parse(&t, "p.toml").unwrap_err().to_string();
        assert!(
            e.contains("p.toml: patient.torque_limit_n_m = 9: must lie in (0, 4]"),
            "{e}"
        );
        let t = PASSIVE.replace("flexion = 60.0", "flexion = -5.0");
        let e = Profile::parse(&t, "p.toml").unwrap_err().to_string();
        assert!(e.contains("patient.range_deg.flexion = -5"), "{e}");
        let t = PASSIVE.replace("safe_state = \"exhaust\"", "safe_state = \"open\"");
        let e = Profile::parse(&t, "p.toml").unwrap_err().to_string();
        assert!(e.contains("patient.safe_state"), "{e}");
    }
}

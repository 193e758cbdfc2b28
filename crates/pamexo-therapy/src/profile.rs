//! Patient profiles (TOML): the wrist's stiffness and damping per DOF (Eq. 11), the permitted
//! range of motion per direction, the torque limit, the largest muscle pressure and angular
//! speed, and the valves' safe state. Example profiles ship compiled in (`passive`, `stiff`,
//! `healthy`, in `profiles/`).

use crate::error::{parse_toml, read_arg, Check, TherapyError};
use pamexo_model::ValveState;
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

//! `[passive]`: the patient's passive wrist (`pamexo_model::passive`), checked and fitted. The
//! end range of each side is fitted here to its published point (`angle_deg`, `moment_n_m`).

use super::Checker;
use crate::error::ScenarioError;
use crate::spec::{JointSpec, PassiveSpec};
use pamexo_model::{EndRange, Model, PassiveWrist, Side};
use std::collections::BTreeMap;

/// Checks a `[passive]` table whose keys start with `prefix` (`passive` in a scenario,
/// `patient.passive` in a patient profile) and fits its end ranges. `origin` names the file.
pub fn passive_wrist(
    spec: &PassiveSpec,
    origin: &str,
    prefix: &str,
) -> Result<PassiveWrist, ScenarioError> {
    let c = Checker {
        origin,
        bounds: None,
    };
    checked(&c, spec, prefix)
}

/// [`passive_wrist`] with the scenario's checker.
fn checked(c: &Checker, spec: &PassiveSpec, prefix: &str) -> Result<PassiveWrist, ScenarioError> {
    let mut wrist = PassiveWrist {
        coupling: c.range(
            &format!("{prefix}.coupling_n_m_per_rad"),
            spec.coupling_n_m_per_rad,
            (-100.0, true),
            (100.0, true),
            "N·m/rad",
        )?,
        ..PassiveWrist::default()
    };
    for (dof, sides) in spec.sides().iter().enumerate() {
        for (i, (name, s)) in sides.iter().enumerate() {
            let k = |f: &str| format!("{prefix}.{name}.{f}");
            let slope = c.range(
                &k("slope_n_m_per_rad"),
                s.slope_n_m_per_rad,
                (0.0, true),
                (100.0, true),
                "N·m/rad",
            )?;
            let deg = |f: &str, v: f64, lo: (f64, bool)| {
                c.range(&k(f), v, lo, (180.0, true), "degrees")
                    .map(f64::to_radians)
            };
            let onset = deg("onset_deg", s.onset_deg, (0.0, true))?;
            let scale = deg("scale_deg", s.scale_deg, (0.1, true))?;
            let angle = deg("angle_deg", s.angle_deg, (0.0, true))?;
            let moment = c.range(
                &k("moment_n_m"),
                s.moment_n_m,
                (0.0, true),
                (50.0, true),
                "N·m (0: no end-range stiffening)",
            )?;
            let end = EndRange::fit(slope, onset, scale, angle, moment)
                .map_err(|e| c.err(k("moment_n_m"), moment, e))?;
            wrist.sides[dof][i] = Side { slope, end };
        }
    }
    wrist.check().map_err(|e| {
        c.err(
            format!("{prefix}.coupling_n_m_per_rad"),
            wrist.coupling,
            e.to_string(),
        )
    })?;
    Ok(wrist)
}

/// `[passive]`, checked even when it sets nothing, into the model: none when it sets nothing;
/// otherwise a wrist's linear stiffness of Eq. (11) must be 0, so that no spring counts twice.
pub(super) fn passive(
    c: &Checker,
    spec: &PassiveSpec,
    joints: &BTreeMap<String, JointSpec>,
    model: Model,
) -> Result<Model, ScenarioError> {
    let wrist = checked(c, spec, "passive")?;
    if !spec.is_active() {
        return Ok(model);
    }
    for (name, j) in joints {
        if j.wrist_stiffness_n_m_per_rad != 0.0 {
            return Err(c.err(
                format!("joints.{name}.wrist_stiffness_n_m_per_rad"),
                j.wrist_stiffness_n_m_per_rad,
                "must be 0 when [passive] sets the wrist's elastic moment (it would count twice)",
            ));
        }
    }
    model
        .with_passive(Some(wrist))
        .map_err(|e| c.err("passive", "-", e.to_string()))
}

#[cfg(test)]
mod tests {
    use crate::compile::{compile, parse};
    use crate::keys::set_f64;

    fn wrist_with(keys: &[(&str, f64)]) -> Result<crate::Scenario, crate::ScenarioError> {
        let text = crate::presets::text("wrist-paper").unwrap();
        let mut spec = parse(&text, "wrist-paper").unwrap().spec;
        for (k, v) in keys {
            spec = set_f64(&spec, k, *v).unwrap();
        }
        compile(spec, "t.toml")
    }

    #[test]
    fn an_empty_table_is_no_passive_wrist_and_a_set_one_reaches_the_model() {
        assert!(wrist_with(&[])
            .unwrap()
            .simulation
            .model
            .passive()
            .is_none());
        let s = wrist_with(&[
            ("passive.extension.slope_n_m_per_rad", 0.25),
            ("passive.extension.onset_deg", 40.0),
            ("passive.extension.scale_deg", 15.0),
            ("passive.extension.angle_deg", 90.0),
            ("passive.extension.moment_n_m", 1.2),
        ])
        .unwrap();
        let m = &s.simulation.model;
        let w = m.passive().expect("a passive wrist");
        assert!((w.moment(90f64.to_radians(), 0.0)[0] + 1.2).abs() < 1e-12);
        // the wrist-paper plant's DOF 0 is fe: the model's moment at 90 degrees of extension
        let y = m.state(&[90f64.to_radians()], &[6e5, 6e5]);
        assert!((m.passive_moment(&y)[0] + 1.2).abs() < 1e-12);
    }

    #[test]
    fn bad_passive_keys_name_the_key_and_say_why() {
        let e = wrist_with(&[("passive.flexion.slope_n_m_per_rad", -1.0)]).unwrap_err();
        assert!(
            e.to_string().contains("passive.flexion.slope_n_m_per_rad"),
            "{e}"
        );
        let e = wrist_with(&[
            ("passive.flexion.slope_n_m_per_rad", 1.0),
            ("passive.flexion.angle_deg", 90.0),
            ("passive.flexion.onset_deg", 40.0),
            ("passive.flexion.moment_n_m", 0.5),
        ])
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("passive.flexion.moment_n_m") && e.contains("slope alone"),
            "{e}"
        );
        let e = wrist_with(&[
            ("passive.coupling_n_m_per_rad", 0.3),
            ("passive.flexion.slope_n_m_per_rad", 0.1),
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("passive.coupling_n_m_per_rad"), "{e}");
        let e = wrist_with(&[
            ("passive.flexion.slope_n_m_per_rad", 0.1),
            ("joints.fe.wrist_stiffness_n_m_per_rad", 3.0),
        ])
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("joints.fe.wrist_stiffness_n_m_per_rad") && e.contains("twice"),
            "{e}"
        );
        let e = wrist_with(&[("passive.radial.scale_deg", 0.0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("passive.radial.scale_deg"), "{e}");
    }
}

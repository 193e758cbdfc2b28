//! The plant's tables compiled: the structure's muscle layout, the flow laws of the valves
//! (Eqs. 1-2, ISO 6358), the muscles' geometry and force laws (Eqs. 3, 4, 7), the joints
//! (Eqs. 8, 11) and the valve settings.

use super::*;

/// Muscle names and signed arm directions per structure: (name, s_fe, s_ru).
pub(super) fn layout(structure: Structure, dofs: &[String]) -> Vec<(String, [f64; MAX_DOF])> {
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

pub(super) fn flow_laws(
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

pub(super) fn muscle_indices(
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
pub(super) fn muscle_geometry(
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
pub(super) fn muscle_geometries(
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

/// Every key under `table` must name a muscle of the plant.
pub(super) fn tables_name_muscles<'k>(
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

/// Checks `[plant]`: its DOFs and structure; returns the muscles per side.
pub(super) fn plant_layout(c: &Checker, plant: &PlantSpec) -> Result<f64, ScenarioError> {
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
pub(super) fn joints(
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
pub(super) fn force_law(c: &Checker, m: &MuscleSpecToml) -> Result<ForceLaw, ScenarioError> {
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
pub(super) fn reproduction_openings(
    c: &Checker,
    r: &ReproductionSpec,
) -> Result<(), ScenarioError> {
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
pub(super) fn valve_settings(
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
pub(super) fn force_scales_per_muscle(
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
pub(super) fn muscle_specs(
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

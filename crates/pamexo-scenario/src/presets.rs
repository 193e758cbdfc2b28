//! Built-in presets. `wrist-paper` is a complete, commented scenario file shipped as text
//! (`presets/wrist-paper.toml`); every variant is that text with a few keys set (and, for the
//! coupled wrist, a line replaced), so what `pamexo preset show` prints is exactly what runs.

const BASE: &str = include_str!("../presets/wrist-paper.toml");
const SCHEDULE_MARKER: &str = "# ---- schedule ----\n";

/// A variant of the base preset.
struct Variant {
    name: &'static str,
    description: &'static str,
    /// Keys set to new values, each with its origin comment (works on any text derived from the
    /// base, e.g. a calibrated one).
    sets: &'static [(&'static str, f64, &'static str)],
    /// (exact line in the base, replacement), for non-numeric keys.
    edits: &'static [(&'static str, &'static str)],
    /// Replacement of the schedule block, if any.
    schedule: Option<&'static str>,
    /// A `[reproduction]` table whose valve openings the variant runs (mode 2).
    openings: Option<&'static str>,
}

const fn mode1(
    name: &'static str,
    description: &'static str,
    sets: &'static [(&'static str, f64, &'static str)],
) -> Variant {
    Variant {
        name,
        description,
        sets,
        edits: &[],
        schedule: None,
        openings: None,
    }
}

/// B_j of the human wrist in Eq. (11), N·m·s/rad (paper, Sect. 7.2).
pub const WRIST_DAMPING: f64 = 0.06;
/// k_j of the human wrist in Eq. (11), N·m/rad (paper, Sect. 7.2).
pub const WRIST_STIFFNESS: f64 = 3.0;

const TA: &str = "schedule.actuation_time_s";
const TA_NOTE: &str = "paper: t_a (Sect. 7.2)";

const VARIANTS: &[Variant] = &[
    mode1("wrist-paper", "Mode 1, t_a = 1.5 s, both DOFs (Figs. 17-a/b/c and 18), paper-faithful pair model, Eq. (8)", &[]),
    mode1("wrist-paper-ta1.0", "Mode 1, t_a = 1 s, both DOFs (Figs. 17, 18), Eq. (8)", &[(TA, 1.0, TA_NOTE)]),
    mode1("wrist-paper-ta0.5", "Mode 1, t_a = 0.5 s, both DOFs (Figs. 17, 18), Eq. (8)", &[(TA, 0.5, TA_NOTE)]),
    mode1("wrist-paper-ta0.3", "Mode 1, t_a = 0.3 s, both DOFs (Figs. 17, 18), Eq. (8)", &[(TA, 0.3, TA_NOTE)]),
    mode1(
        "wrist-paper-eq11",
        "Mode 1, t_a = 1.5 s, with the human wrist of Eq. (11) on flexion/extension (Fig. 22)",
        &[
            ("joints.fe.wrist_damping_n_m_s_per_rad", WRIST_DAMPING, "paper: B_j of Eq. (11), Sect. 7.2"),
            ("joints.fe.wrist_stiffness_n_m_per_rad", WRIST_STIFFNESS, "paper: k_j of Eq. (11), Sect. 7.2"),
        ],
    ),
    Variant { name: "wrist-paper-mode2-0.5hz", description: "Mode 2 at 0.5 Hz, both DOFs (Fig. 24)", sets: &[], edits: &[], schedule: Some(MODE2_05), openings: Some("mode2_0p5hz") },
    Variant { name: "wrist-paper-mode2-5hz", description: "Mode 2 at 5 Hz, both DOFs (Fig. 25)", sets: &[], edits: &[], schedule: Some(MODE2_5), openings: Some("mode2_5hz") },
    Variant { name: "wrist-paper-mode2-15hz", description: "Mode 2 at 15 Hz, both DOFs (Fig. 26)", sets: &[], edits: &[], schedule: Some(MODE2_15), openings: Some("mode2_15hz") },
    Variant {
        name: "wrist-coupled",
        description: "Mode 1, t_a = 1.5 s on the coupled four-muscle wrist: both upper muscles exhaust (flexion/extension)",
        sets: &[],
        edits: &[
            ("structure = \"pairs\"               # paper: Eq. (8), one antagonistic pair per DOF (\"PAM-1 / PAM-2\")", "structure = \"coupled\"             # chosen: the four real muscles acting on both DOFs (docs/model.md)"),
        ],
        schedule: Some(COUPLED),
        openings: None,
    },
];

const MODE2_05: &str = "[schedule]
# Mode 2 (docs/model.md): one muscle of each pair charges while the other exhausts, swapping every
# half period.
kind = \"mode2\"
first = [\"fe_ext\", \"ru_uln\"]
second = [\"fe_flex\", \"ru_rad\"]
frequency_hz = 0.5                        # paper: Sect. 7.3
cycles = 2                                # chosen
";
const MODE2_5: &str = "[schedule]
# Mode 2 (docs/model.md): one muscle of each pair charges while the other exhausts, swapping every
# half period.
kind = \"mode2\"
first = [\"fe_ext\", \"ru_uln\"]
second = [\"fe_flex\", \"ru_rad\"]
frequency_hz = 5.0                        # paper: Sect. 7.3
cycles = 10                               # chosen: 2 s
";
const MODE2_15: &str = "[schedule]
# Mode 2 (docs/model.md): one muscle of each pair charges while the other exhausts, swapping every
# half period.
kind = \"mode2\"
first = [\"fe_ext\", \"ru_uln\"]
second = [\"fe_flex\", \"ru_rad\"]
frequency_hz = 15.0                       # paper: Sect. 7.3
cycles = 30                               # chosen: 2 s
";
const COUPLED: &str = "[schedule]
# Mode 1 on the coupled wrist: both upper muscles exhaust, hold and re-charge; the lower ones
# stay blocked. Equal ulnar/radial arms keep theta_ru at 0.
kind = \"mode1\"
active = [\"upper_ulnar\", \"upper_radial\"]
actuation_time_s = 1.5                    # paper: t_a (Sect. 7.2)
hold_time_s = 1.0                         # chosen
";

/// Names of every preset, the base first.
pub fn names() -> Vec<&'static str> {
    VARIANTS.iter().map(|v| v.name).collect()
}

/// One-line description of a preset.
pub fn description(name: &str) -> Option<&'static str> {
    VARIANTS
        .iter()
        .find(|v| v.name == name)
        .map(|v| v.description)
}

/// The complete text of preset `name`.
pub fn text(name: &str) -> Option<String> {
    apply_variant(BASE, name)
}

/// The base preset text shipped with pamexo.
pub fn base() -> &'static str {
    BASE
}

/// Applies the edits of variant `name` to `base`, a text derived from the base preset (for
/// example with calibrated values): the variant's lines must still be present.
pub fn apply_variant(base: &str, name: &str) -> Option<String> {
    let v = VARIANTS.iter().find(|v| v.name == name)?;
    let mut text = base.to_string();
    text = text.replacen(
        "name = \"wrist-paper\"",
        &format!("name = \"{}\"", v.name),
        1,
    );
    text = text.replacen(
        &format!("description = \"{}\"", VARIANTS[0].description),
        &format!("description = \"{}\"", v.description),
        1,
    );
    for (old, new) in v.edits {
        text = text.replacen(old, new, 1);
    }
    for (key, value, note) in v.sets {
        text = crate::set_value(&text, key, *value, Some(note)).ok()?;
    }
    if let Some(table) = v.openings {
        text = set_openings(&text, table)?;
    }
    if let Some(schedule) = v.schedule {
        let cut = text
            .find(SCHEDULE_MARKER)
            .map_or(text.len(), |i| i + SCHEDULE_MARKER.len());
        text.truncate(cut);
        text.push_str(schedule);
    }
    Some(text)
}

/// Sets `[valves]` to the openings of the text's own `[reproduction.<table>]`.
fn set_openings(text: &str, table: &str) -> Option<String> {
    let spec: crate::spec::ScenarioSpec = toml::from_str(text).ok()?;
    let mut text = text.to_string();
    for leaf in ["charge_effective_area_mm2", "discharge_effective_area_mm2"] {
        let key = format!("reproduction.{table}.{leaf}");
        let v = crate::keys::get_f64(&spec, &key).ok()?;
        let note = format!("{key}: the opening of this experiment");
        text = crate::set_value(&text, &format!("valves.{leaf}"), v, Some(&note)).ok()?;
    }
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_edit_applies_to_the_base_exactly_once() {
        for v in VARIANTS {
            for (old, _) in v.edits {
                assert_eq!(BASE.matches(old).count(), 1, "{}: {old}", v.name);
            }
        }
        assert_eq!(BASE.matches(SCHEDULE_MARKER).count(), 1);
        assert!(BASE.contains(&format!("description = \"{}\"", VARIANTS[0].description)));
    }

    #[test]
    fn every_preset_compiles_and_carries_its_name() {
        for name in names() {
            let text = text(name).unwrap();
            let s = crate::parse(&text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(s.name, name);
            assert_eq!(s.description, description(name).unwrap());
        }
    }
}

#[cfg(test)]
mod doc_tests {
    /// Every key the shipped preset uses is documented in docs/scenario.md.
    #[test]
    fn every_key_of_the_preset_is_in_the_reference() {
        let doc = include_str!("../../../docs/scenario.md");
        for line in super::BASE.lines() {
            let line = line.trim();
            if line.starts_with('#') || line.starts_with('[') || !line.contains('=') {
                continue;
            }
            let key = line.split('=').next().unwrap().trim();
            assert!(
                doc.contains(&format!("`{key}`")),
                "docs/scenario.md lacks `{key}`"
            );
        }
    }
}

//! The raw, deserialised scenario file. Every key's unit is in its name; unknown keys are
//! rejected. Nothing here is validated: [`crate::compile()`] checks ranges and builds the model.
//! The reference of every key is `docs/scenario.md`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// `[scenario]`: name and description.
    pub scenario: MetaSpec,
    /// `[environment]`: atmosphere, supply, gas.
    #[serde(default)]
    pub environment: EnvironmentSpec,
    /// `[chamber]`: polytropic indices.
    #[serde(default)]
    pub chamber: ChamberSpec,
    /// `[plant]`: structure and DOFs.
    pub plant: PlantSpec,
    /// `[joints.<dof>]`: mechanics of each DOF.
    pub joints: BTreeMap<String, JointSpec>,
    /// `[muscle]`: the muscle type of every muscle.
    pub muscle: MuscleSpecToml,
    /// `[valves]`: flow control valves.
    pub valves: ValvesSpec,
    /// `[initial]`: initial pressures and angles.
    pub initial: InitialSpec,
    /// `[schedule]`: the valve timeline.
    pub schedule: ScheduleSpec,
    /// `[simulation]`: end time and output grid.
    #[serde(default)]
    pub simulation: SimulationSpec,
    /// `[solver]`: integrator.
    #[serde(default)]
    pub solver: SolverSpec,
    /// `[safety]`: the relief valves and the supply shut-off valve.
    #[serde(default)]
    pub safety: SafetySpec,
    /// `[passive]`: the patient's passive wrist beyond Eq. (11) (all zero: none).
    #[serde(default)]
    pub passive: PassiveSpec,
    /// `[reproduction]`: the device knobs of the paper's experiments, read by
    /// `pamexo reproduce` (ignored by `pamexo simulate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reproduction: Option<ReproductionSpec>,
}

/// `[passive]`: the patient's passive wrist moment over both angles (`pamexo-model`'s
/// `passive` module). Every slope and moment 0 (the default): no passive wrist, Eq. (11)'s
/// `wrist_stiffness_n_m_per_rad` alone.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PassiveSpec {
    /// k_c, the off-diagonal stiffness between flexion/extension and radial/ulnar, N·m/rad.
    pub coupling_n_m_per_rad: f64,
    /// `[passive.flexion]`.
    pub flexion: PassiveSideSpec,
    /// `[passive.extension]`.
    pub extension: PassiveSideSpec,
    /// `[passive.radial]`.
    pub radial: PassiveSideSpec,
    /// `[passive.ulnar]`.
    pub ulnar: PassiveSideSpec,
}

impl PassiveSpec {
    /// The sides in the model's order: `[[flexion, extension], [radial, ulnar]]`, with names.
    pub fn sides(&self) -> [[(&'static str, &PassiveSideSpec); 2]; 2] {
        [
            [("flexion", &self.flexion), ("extension", &self.extension)],
            [("radial", &self.radial), ("ulnar", &self.ulnar)],
        ]
    }

    /// Whether it sets any moment (a slope, the coupling or an end-range moment non-zero).
    pub fn is_active(&self) -> bool {
        self.coupling_n_m_per_rad != 0.0
            || self
                .sides()
                .iter()
                .flatten()
                .any(|(_, s)| s.slope_n_m_per_rad != 0.0 || s.moment_n_m != 0.0)
    }
}

/// One side of one DOF of `[passive]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PassiveSideSpec {
    /// The slope near neutral on this side, N·m/rad.
    pub slope_n_m_per_rad: f64,
    /// Where the end-range stiffening begins, degrees from neutral (a magnitude).
    pub onset_deg: f64,
    /// The angle over which it grows by e, degrees.
    pub scale_deg: f64,
    /// The published angle (degrees from neutral, a magnitude) the end range is fitted at.
    pub angle_deg: f64,
    /// The published passive moment at `angle_deg`, N·m (0: no end-range stiffening).
    pub moment_n_m: f64,
}

impl Default for PassiveSideSpec {
    fn default() -> Self {
        PassiveSideSpec {
            slope_n_m_per_rad: 0.0,
            onset_deg: 0.0,
            scale_deg: 10.0,
            angle_deg: 0.0,
            moment_n_m: 0.0,
        }
    }
}

/// `[reproduction]`: what differs between the paper's experiments on the device. The mode-1
/// experiments run the file's own `[valves]` and `[schedule]` (its `hold_time_s`); each
/// mode-2 frequency has its own openings of the flow-control valves.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ReproductionSpec {
    /// `[reproduction.mode2_0p5hz]`: openings at 0.5 Hz (Fig. 24).
    pub mode2_0p5hz: OpeningsSpec,
    /// `[reproduction.mode2_5hz]`: openings at 5 Hz (Fig. 25).
    pub mode2_5hz: OpeningsSpec,
    /// `[reproduction.mode2_15hz]`: openings at 15 Hz (Fig. 26).
    pub mode2_15hz: OpeningsSpec,
}

impl ReproductionSpec {
    /// The mode-2 experiments: (table name, frequency in Hz, openings).
    pub fn mode2(&self) -> [(&'static str, f64, &OpeningsSpec); 3] {
        [
            ("mode2_0p5hz", 0.5, &self.mode2_0p5hz),
            ("mode2_5hz", 5.0, &self.mode2_5hz),
            ("mode2_15hz", 15.0, &self.mode2_15hz),
        ]
    }
}

/// Openings of the flow-control valves of one experiment (orifice law), mm².
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OpeningsSpec {
    /// C·A of the charging path, mm².
    pub charge_effective_area_mm2: f64,
    /// C·A of the discharging path, mm².
    pub discharge_effective_area_mm2: f64,
}

/// `[scenario]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MetaSpec {
    /// Short name.
    pub name: String,
    /// One-line description.
    #[serde(default)]
    pub description: String,
}

/// `[environment]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentSpec {
    /// Atmospheric pressure, bar abs.
    pub atmosphere_bar_abs: f64,
    /// Regulated supply pressure, bar abs.
    pub supply_bar_abs: f64,
    /// Air temperature, K.
    pub temperature_k: f64,
    /// Specific gas constant, J/(kg·K).
    pub gas_constant_j_per_kg_k: f64,
    /// Ratio of specific heats.
    pub gamma: f64,
}

impl Default for EnvironmentSpec {
    fn default() -> Self {
        EnvironmentSpec {
            atmosphere_bar_abs: 1.0,
            supply_bar_abs: 6.0,
            temperature_k: 293.15,
            gas_constant_j_per_kg_k: 287.0,
            gamma: 1.4,
        }
    }
}

/// `[chamber]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChamberSpec {
    /// Polytropic index while charging (Eq. 5); default gamma.
    pub charging_index: Option<f64>,
    /// Polytropic index while discharging (Eq. 6).
    pub discharging_index: f64,
    /// Polytropic index while blocked.
    pub blocked_index: f64,
}

impl Default for ChamberSpec {
    fn default() -> Self {
        ChamberSpec {
            charging_index: None,
            discharging_index: 1.0,
            blocked_index: 1.0,
        }
    }
}

/// Plant structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Structure {
    /// One antagonistic pair per DOF (the paper's Eq. 8 model).
    Pairs,
    /// Four muscles acting on both DOFs.
    Coupled,
}

/// `[plant]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// `pairs` or `coupled`.
    pub structure: Structure,
    /// DOFs simulated: a subset of `["fe", "ru"]` (pairs), both (coupled).
    pub dofs: Vec<String>,
    /// Pairs only: identical muscles in parallel per side (a whole number).
    #[serde(default = "one_muscle")]
    pub muscles_per_side: u32,
}

fn one_muscle() -> u32 {
    1
}

fn one() -> f64 {
    1.0
}

/// `[joints.<dof>]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// I, kg·m².
    pub inertia_kg_m2: f64,
    /// B_v, N·m·s/rad.
    pub bearing_damping_n_m_s_per_rad: f64,
    /// B_j, N·m·s/rad.
    #[serde(default)]
    pub wrist_damping_n_m_s_per_rad: f64,
    /// k_j, N·m/rad.
    #[serde(default)]
    pub wrist_stiffness_n_m_per_rad: f64,
    /// r, m.
    pub radius_m: f64,
}

/// Force law names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ForceLawName {
    /// Eq. (3).
    Sarosi,
    /// Geometric.
    ChouHannaford,
    /// Tondu-Lopez.
    TonduLopez,
}

/// Pressure unit of force-law coefficients (gauge).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PressureUnit {
    /// bar gauge.
    Bar,
    /// kPa gauge.
    Kpa,
    /// Pa gauge.
    Pa,
}

impl PressureUnit {
    /// Pascal per unit.
    pub fn pascal(self) -> f64 {
        match self {
            PressureUnit::Bar => 1e5,
            PressureUnit::Kpa => 1e3,
            PressureUnit::Pa => 1.0,
        }
    }
}

/// Contraction unit of force-law coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ContractionUnit {
    /// Percent.
    Percent,
    /// Fraction.
    Fraction,
}

impl ContractionUnit {
    /// Fraction per unit.
    pub fn fraction(self) -> f64 {
        match self {
            ContractionUnit::Percent => 0.01,
            ContractionUnit::Fraction => 1.0,
        }
    }
}

/// `[muscle.sarosi]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SarosiSpec {
    /// Unit of P in the coefficients (gauge).
    pub pressure_unit: PressureUnit,
    /// Unit of eps in the coefficients.
    pub contraction_unit: ContractionUnit,
    /// a, N per pressure unit.
    pub a: f64,
    /// b, N.
    pub b: f64,
    /// c, per contraction unit.
    pub c: f64,
    /// d, N per (pressure unit · contraction unit).
    pub d: f64,
    /// e, N per pressure unit.
    pub e: f64,
    /// f, N.
    pub f: f64,
}

/// `[muscle.tondu_lopez]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TonduLopezSpec {
    /// r0, m.
    pub rest_radius_m: f64,
    /// alpha0, degrees.
    pub rest_braid_angle_deg: f64,
    /// k, dimensionless.
    pub k: f64,
}

/// `[muscle]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleSpecToml {
    /// L0, m.
    pub rest_length_m: f64,
    /// B, m (with `turns`; or give the rest shape instead).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thread_length_m: Option<f64>,
    /// n (with `thread_length_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turns: Option<f64>,
    /// alpha0, the braid angle at rest, degrees (with `rest_diameter_mm`, instead of B and n).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_braid_angle_deg: Option<f64>,
    /// D0, the inner diameter at rest, mm (with `rest_braid_angle_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_diameter_mm: Option<f64>,
    /// Force-law scale s: the muscle pulls s times its law's force (default 1).
    #[serde(default = "one")]
    pub force_scale: f64,
    /// Per-muscle factors on top of `force_scale` (muscle-to-muscle scatter), by muscle name.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub force_scale_per_muscle: BTreeMap<String, f64>,
    /// Per-muscle geometry (`[muscle.muscles.<muscle>]`), overriding the keys above for one
    /// muscle (mixed muscles).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub muscles: BTreeMap<String, MuscleGeometrySpec>,
    /// V_dead, ml.
    #[serde(default)]
    pub dead_volume_ml: f64,
    /// eps_mount, percent.
    pub mount_contraction_percent: f64,
    /// Force law.
    pub force_law: ForceLawName,
    /// Sarosi coefficients (required when `force_law = "sarosi"`).
    pub sarosi: Option<SarosiSpec>,
    /// Tondu-Lopez parameters (required when `force_law = "tondu-lopez"`).
    pub tondu_lopez: Option<TonduLopezSpec>,
}

/// `[muscle.muscles.<muscle>]`: the geometry of one muscle where it differs from `[muscle]`'s.
/// A key left out keeps the shared value. The braid has two forms, (B, n) and the rest shape
/// (alpha0, D0): a key of the shared form replaces that key alone; keys of the other form
/// replace the shared braid and must then give their form whole.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleGeometrySpec {
    /// L0, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_length_m: Option<f64>,
    /// B, m (with `turns`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thread_length_m: Option<f64>,
    /// n (with `thread_length_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turns: Option<f64>,
    /// alpha0, degrees (with `rest_diameter_mm`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_braid_angle_deg: Option<f64>,
    /// D0, mm (with `rest_braid_angle_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_diameter_mm: Option<f64>,
    /// V_dead, ml.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_volume_ml: Option<f64>,
    /// eps_mount, percent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount_contraction_percent: Option<f64>,
}

/// The geometry keys of one muscle, after the per-muscle keys are laid over the shared ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleShape {
    /// L0, m.
    pub rest_length_m: f64,
    /// B, m.
    pub thread_length_m: Option<f64>,
    /// n.
    pub turns: Option<f64>,
    /// alpha0, degrees.
    pub rest_braid_angle_deg: Option<f64>,
    /// D0, mm.
    pub rest_diameter_mm: Option<f64>,
    /// V_dead, ml.
    pub dead_volume_ml: f64,
    /// eps_mount, percent.
    pub mount_contraction_percent: f64,
}

impl MuscleSpecToml {
    /// The shared geometry of `[muscle]`.
    pub fn shape(&self) -> MuscleShape {
        MuscleShape {
            rest_length_m: self.rest_length_m,
            thread_length_m: self.thread_length_m,
            turns: self.turns,
            rest_braid_angle_deg: self.rest_braid_angle_deg,
            rest_diameter_mm: self.rest_diameter_mm,
            dead_volume_ml: self.dead_volume_ml,
            mount_contraction_percent: self.mount_contraction_percent,
        }
    }

    /// The geometry of muscle `name`: the shared one with its `[muscle.muscles.<name>]` keys
    /// laid over it.
    pub fn shape_of(&self, name: &str) -> MuscleShape {
        let shared = self.shape();
        let Some(o) = self.muscles.get(name) else {
            return shared;
        };
        // the braid's two forms: (B, n) and the rest shape (alpha0, D0)
        let threads = o.thread_length_m.is_some() || o.turns.is_some();
        let shape = o.rest_braid_angle_deg.is_some() || o.rest_diameter_mm.is_some();
        let keep = |own: Option<f64>, shared: Option<f64>, other_form_only: bool| {
            if other_form_only {
                own
            } else {
                own.or(shared)
            }
        };
        MuscleShape {
            rest_length_m: o.rest_length_m.unwrap_or(shared.rest_length_m),
            thread_length_m: keep(o.thread_length_m, shared.thread_length_m, shape && !threads),
            turns: keep(o.turns, shared.turns, shape && !threads),
            rest_braid_angle_deg: keep(
                o.rest_braid_angle_deg,
                shared.rest_braid_angle_deg,
                threads && !shape,
            ),
            rest_diameter_mm: keep(
                o.rest_diameter_mm,
                shared.rest_diameter_mm,
                threads && !shape,
            ),
            dead_volume_ml: o.dead_volume_ml.unwrap_or(shared.dead_volume_ml),
            mount_contraction_percent: o
                .mount_contraction_percent
                .unwrap_or(shared.mount_contraction_percent),
        }
    }
}

/// Flow law names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FlowLawName {
    /// Eqs. (1)-(2) with C·A.
    Orifice,
    /// ISO 6358 with C and b.
    Iso6358,
}

/// Conductances of one muscle's valve; also the per-muscle override table.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ConductanceSpec {
    /// Orifice law: C·A of the charging path, mm².
    pub charge_effective_area_mm2: Option<f64>,
    /// Orifice law: C·A of the discharging path, mm².
    pub discharge_effective_area_mm2: Option<f64>,
    /// ISO 6358: C of the charging path, l/(s·bar) (ANR).
    pub charge_sonic_conductance_l_per_s_bar: Option<f64>,
    /// ISO 6358: b of the charging path.
    pub charge_critical_ratio: Option<f64>,
    /// ISO 6358: C of the discharging path, l/(s·bar) (ANR).
    pub discharge_sonic_conductance_l_per_s_bar: Option<f64>,
    /// ISO 6358: b of the discharging path.
    pub discharge_critical_ratio: Option<f64>,
}

/// Regularisation switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RegularisationName {
    /// Linear above `regularisation_ratio`.
    Linear,
    /// Exact law.
    Off,
}

/// `[valves]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ValvesSpec {
    /// Flow law of every flow control valve.
    pub law: FlowLawName,
    /// Orifice law: C·A of the charging path, mm².
    pub charge_effective_area_mm2: Option<f64>,
    /// Orifice law: C·A of the discharging path, mm².
    pub discharge_effective_area_mm2: Option<f64>,
    /// ISO 6358: C of the charging path, l/(s·bar) (ANR).
    pub charge_sonic_conductance_l_per_s_bar: Option<f64>,
    /// ISO 6358: b of the charging path.
    pub charge_critical_ratio: Option<f64>,
    /// ISO 6358: C of the discharging path, l/(s·bar) (ANR).
    pub discharge_sonic_conductance_l_per_s_bar: Option<f64>,
    /// ISO 6358: b of the discharging path.
    pub discharge_critical_ratio: Option<f64>,
    /// Regularisation near equilibrium.
    #[serde(default = "linear")]
    pub regularisation: RegularisationName,
    /// Ratio above which the law is linear.
    #[serde(default = "ratio")]
    pub regularisation_ratio: f64,
    /// DCV switching delay, ms.
    #[serde(default)]
    pub switching_delay_ms: f64,
    /// Per-muscle overrides.
    #[serde(default)]
    pub muscles: BTreeMap<String, ConductanceSpec>,
}

impl ValvesSpec {
    /// The conductances given for every valve.
    pub fn shared(&self) -> ConductanceSpec {
        ConductanceSpec {
            charge_effective_area_mm2: self.charge_effective_area_mm2,
            discharge_effective_area_mm2: self.discharge_effective_area_mm2,
            charge_sonic_conductance_l_per_s_bar: self.charge_sonic_conductance_l_per_s_bar,
            charge_critical_ratio: self.charge_critical_ratio,
            discharge_sonic_conductance_l_per_s_bar: self.discharge_sonic_conductance_l_per_s_bar,
            discharge_critical_ratio: self.discharge_critical_ratio,
        }
    }
}

fn linear() -> RegularisationName {
    RegularisationName::Linear
}
fn ratio() -> f64 {
    0.9999
}

/// `[initial]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// P_init of every muscle, bar abs.
    pub pressure_bar_abs: f64,
    /// Per-muscle overrides, bar abs.
    #[serde(default)]
    pub pressures_bar_abs: BTreeMap<String, f64>,
    /// Initial angles per DOF, degrees (default 0).
    #[serde(default)]
    pub angles_deg: BTreeMap<String, f64>,
}

/// Valve state in files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ValveStateName {
    /// Supply to muscle.
    Charge,
    /// Closed.
    Block,
    /// Muscle to atmosphere.
    Exhaust,
}

/// One timeline entry.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimelineEntry {
    /// Time the states take effect, s.
    pub time_s: f64,
    /// New state of the named valves; the others keep theirs.
    pub valves: BTreeMap<String, ValveStateName>,
}

/// `[schedule]`. Read by [`ScheduleSpec::deserialize`] through the variant named by `kind`, so a
/// wrong key or type inside names its key (serde's internally tagged enums lose the path).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ScheduleSpec {
    /// Mode 1.
    Mode1 {
        /// Muscles that exhaust, hold and re-charge.
        active: Vec<String>,
        /// t_a, s.
        actuation_time_s: f64,
        /// t_hold, s.
        hold_time_s: f64,
    },
    /// Mode 2.
    Mode2 {
        /// Muscles that charge in the first half period.
        first: Vec<String>,
        /// Muscles that exhaust in the first half period.
        second: Vec<String>,
        /// Hz.
        frequency_hz: f64,
        /// Number of periods.
        cycles: u32,
    },
    /// Hand-written timeline.
    Timeline {
        /// Entries in time order.
        entries: Vec<TimelineEntry>,
    },
    /// Every valve blocked (no other key).
    Blocked {},
}

mod schedule_fields {
    //! The keys of each schedule kind, read with their paths.
    use super::TimelineEntry;
    use serde::Deserialize;

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Mode1 {
        pub active: Vec<String>,
        pub actuation_time_s: f64,
        pub hold_time_s: f64,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Mode2 {
        pub first: Vec<String>,
        pub second: Vec<String>,
        pub frequency_hz: f64,
        pub cycles: u32,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Timeline {
        pub entries: Vec<TimelineEntry>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct Blocked {}
}

/// Prefix of a schedule error that names the key inside `[schedule]` (read by
/// [`crate::parse`] to report the full key and its line).
pub const SCHEDULE_KEY_PREFIX: &str = "at key `";

fn fields<T: serde::de::DeserializeOwned>(rest: toml::Value) -> Result<T, String> {
    serde_path_to_error::deserialize(rest).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        if path.is_empty() || path == "." {
            inner
        } else {
            format!("{SCHEDULE_KEY_PREFIX}{path}`: {inner}")
        }
    })
}

impl<'de> Deserialize<'de> for ScheduleSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let toml::Value::Table(mut table) = toml::Value::deserialize(d)? else {
            return Err(D::Error::custom("`schedule` must be a table"));
        };
        let kinds = "one of \"mode1\", \"mode2\", \"timeline\", \"blocked\"";
        let kind = match table.remove("kind") {
            Some(toml::Value::String(k)) => k,
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "{SCHEDULE_KEY_PREFIX}kind`: {other} is not {kinds}"
                )))
            }
            None => return Err(D::Error::custom(format!("missing key `kind`: {kinds}"))),
        };
        let rest = toml::Value::Table(table);
        let spec = match kind.as_str() {
            "mode1" => fields::<schedule_fields::Mode1>(rest).map(|m| ScheduleSpec::Mode1 {
                active: m.active,
                actuation_time_s: m.actuation_time_s,
                hold_time_s: m.hold_time_s,
            }),
            "mode2" => fields::<schedule_fields::Mode2>(rest).map(|m| ScheduleSpec::Mode2 {
                first: m.first,
                second: m.second,
                frequency_hz: m.frequency_hz,
                cycles: m.cycles,
            }),
            "timeline" => fields::<schedule_fields::Timeline>(rest)
                .map(|m| ScheduleSpec::Timeline { entries: m.entries }),
            "blocked" => fields::<schedule_fields::Blocked>(rest).map(|_| ScheduleSpec::Blocked {}),
            other => Err(format!(
                "{SCHEDULE_KEY_PREFIX}kind`: {other:?} is not {kinds}"
            )),
        };
        spec.map_err(D::Error::custom)
    }
}

/// `[simulation]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// End time, s; default: last switch + settle time.
    pub end_time_s: Option<f64>,
    /// Time simulated after the last switch when no end time is given, s.
    pub settle_time_s: f64,
    /// Output grid spacing, ms.
    pub output_interval_ms: f64,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        SimulationSpec {
            end_time_s: None,
            settle_time_s: 1.0,
            output_interval_ms: 1.0,
        }
    }
}

/// Integration methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MethodName {
    /// Adaptive DOPRI5.
    Dopri5,
    /// Fixed-step RK4.
    Rk4,
    /// The stiff RODAS4.
    Rodas4,
    /// DOPRI5, RODAS4 where a segment turns stiff.
    Auto,
}

/// `[safety]`: the pneumatic safety elements of the circuit (ISO 4414). A relief valve on every
/// muscle (only when `relief_pressure_bar_abs` is given) and the supply shut-off / dump valve
/// upstream of all directional valves, which a supervisor commands.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySpec {
    /// Cracking pressure of the relief valves, bar abs (absent: no relief valves).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relief_pressure_bar_abs: Option<f64>,
    /// Overpressure above cracking at which a relief valve is fully open, mbar.
    pub relief_full_lift_mbar: f64,
    /// Effective area of a fully open relief valve, mm².
    pub relief_area_mm2: f64,
    /// Time from the shut-off command until the supply line is at atmosphere, ms.
    pub shutoff_response_ms: f64,
    /// Effective area of the dump (quick-exhaust) valve on every muscle port, mm² (0: none).
    pub muscle_dump_area_mm2: f64,
    /// Time from the dump command until the dump valves are open, ms.
    pub muscle_dump_response_ms: f64,
}

impl Default for SafetySpec {
    fn default() -> Self {
        SafetySpec {
            relief_pressure_bar_abs: None,
            relief_full_lift_mbar: 3.0,
            relief_area_mm2: 0.5,
            shutoff_response_ms: 10.0,
            muscle_dump_area_mm2: 10.0,
            muscle_dump_response_ms: 5.0,
        }
    }
}

/// `[solver]`
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    /// Method.
    pub method: MethodName,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance of angles, rad.
    pub atol_angle_rad: f64,
    /// Absolute tolerance of rates, rad/s.
    pub atol_rate_rad_per_s: f64,
    /// Absolute tolerance of pressures, Pa.
    pub atol_pressure_pa: f64,
    /// Largest adaptive step, ms.
    pub max_step_ms: Option<f64>,
    /// RK4 step, ms.
    pub fixed_step_ms: f64,
    /// Step budget per segment.
    pub max_steps: usize,
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            method: MethodName::Auto,
            rtol: 1e-6,
            atol_angle_rad: 1e-8,
            atol_rate_rad_per_s: 1e-6,
            atol_pressure_pa: 1e-3,
            max_step_ms: None,
            fixed_step_ms: 0.1,
            max_steps: 1_000_000,
        }
    }
}

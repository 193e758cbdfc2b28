//! The experiments of the paper's Sect. 7, run from one reproduction file: one physical
//! parameter set plus the device knobs of each experiment (`[reproduction]`: the mode-2
//! openings per frequency; the mode-1 hold time is the file's own `schedule.hold_time_s`).
//!
//! Each experiment group ([`Group`]) runs its simulations and keeps the raw readings
//! ([`Measurements`]); the paper's rows are computed from them, one function per row, in
//! [`crate::rows`]. Groups are independent, so a calibration re-runs only the groups a
//! parameter moves ([`affected_groups`]).

use pamexo_scenario::spec::{ScenarioSpec, ScheduleSpec};
use pamexo_scenario::{compile, Scenario};
use pamexo_sim::control::{track, Controller, MinimumJerk, PressureSource, TrackingSample};
use pamexo_sim::{simulate, Column};
use rayon::prelude::*;

/// Actuation timings of mode 1, s (Sect. 7.2).
pub const TIMINGS: [f64; 4] = [1.5, 1.0, 0.5, 0.3];
/// P_init of the Fig. 21 sweep, bar abs.
pub const P_INIT: [f64; 7] = [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
/// Mode-2 periods simulated per frequency (0.5, 5, 15 Hz): 4 s, 2 s, 2 s.
const MODE2_CYCLES: [u32; 3] = [2, 10, 30];
/// Settling criterion of the Eq. (11) - (8) comparison, deg/s (paper-results row definition).
pub const SETTLED_DEG_PER_S: f64 = 0.1;
/// Longest hold the Eq. (11) comparison may lengthen to, s.
const MAX_SETTLE_HOLD_S: f64 = 16.0;

/// What the experiments are run from.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// The reproduction scenario: a mode-1, pairs scenario with a `[reproduction]` table.
    pub spec: ScenarioSpec,
    /// Closed-loop bandwidth of the controller's pole placement, rad/s.
    pub control_bandwidth: f64,
    /// Pressure source of the controller.
    pub control_source: PressureSource,
}

/// Time constant of the controller's first-order pressure source, s (chosen: the response of a
/// fast proportional pressure regulator, 10 ms).
pub const CONTROL_LAG: f64 = 0.01;
/// Closed-loop bandwidth of the controller (rad/s), by the rule w_c = 1 / (2.5 tau): the
/// pressure lag then costs 22 degrees of phase at w_c. A double pole at -40 rad/s.
pub const CONTROL_BANDWIDTH: f64 = 1.0 / (2.5 * CONTROL_LAG);

impl Setup {
    /// A setup from a reproduction file's text; `origin` names it in errors. The file must be
    /// a mode-1 scenario of the pair model on both DOFs with a `[reproduction]` table.
    pub fn from_text(text: &str, origin: &str) -> Result<Self, String> {
        let s = pamexo_scenario::parse(text, origin).map_err(|e| e.to_string())?;
        Self::from_spec(s.spec, origin)
    }

    /// A setup from a parsed reproduction spec (checked as in [`Setup::from_text`]).
    pub fn from_spec(spec: ScenarioSpec, origin: &str) -> Result<Self, String> {
        if spec.reproduction.is_none() {
            return Err(format!(
                "{origin}: reproduction: (missing) a reproduction file needs the table [reproduction] with mode2_0p5hz, mode2_5hz and mode2_15hz (the mode-2 openings), as in `pamexo preset show wrist-paper`"
            ));
        }
        if !matches!(spec.schedule, ScheduleSpec::Mode1 { .. }) {
            return Err(format!(
                "{origin}: schedule.kind: a reproduction file runs mode 1 (kind = \"mode1\"); its hold_time_s is the hold of the mode-1 experiments"
            ));
        }
        if spec.plant.dofs != ["fe", "ru"]
            || spec.plant.structure != pamexo_scenario::spec::Structure::Pairs
        {
            return Err(format!(
                "{origin}: plant: a reproduction file needs structure = \"pairs\" and dofs = [\"fe\", \"ru\"] (the paper's Eq. (8) model of both DOFs)"
            ));
        }
        let setup = Setup {
            spec,
            control_bandwidth: CONTROL_BANDWIDTH,
            control_source: PressureSource::Lag { tau: CONTROL_LAG },
        };
        // every experiment's scenario must compile
        setup
            .mode1(1.5, 1.0, false)
            .map_err(|e| format!("{origin}: {e}"))?;
        for k in 0..3 {
            setup.mode2(k).map_err(|e| format!("{origin}: {e}"))?;
        }
        Ok(setup)
    }

    /// A setup from a spec known to be a reproduction spec (the calibration's candidates: the
    /// same file with other numbers), without the checks of [`Setup::from_spec`].
    pub fn unchecked(spec: ScenarioSpec) -> Self {
        Setup {
            spec,
            control_bandwidth: CONTROL_BANDWIDTH,
            control_source: PressureSource::Lag { tau: CONTROL_LAG },
        }
    }

    /// The shipped `wrist-paper` preset.
    pub fn shipped() -> Self {
        Self::from_text(pamexo_scenario::presets::base(), "preset wrist-paper")
            .expect("the shipped preset is a reproduction file")
    }

    /// The file's mode-1 hold time, s.
    pub fn hold_time(&self) -> f64 {
        match &self.spec.schedule {
            ScheduleSpec::Mode1 { hold_time_s, .. } => *hold_time_s,
            _ => unreachable!("checked by Setup::from_spec"),
        }
    }

    /// The mode-1 scenario at actuation time `ta` and hold `hold` (s), optionally with the
    /// wrist of Eq. (11) on flexion/extension (B_j = 0.06 N·m·s/rad, k_j = 3 N·m/rad).
    pub fn mode1(&self, ta: f64, hold: f64, eq11: bool) -> Result<Scenario, String> {
        let mut spec = self.spec.clone();
        if let ScheduleSpec::Mode1 {
            actuation_time_s,
            hold_time_s,
            ..
        } = &mut spec.schedule
        {
            *actuation_time_s = ta;
            *hold_time_s = hold;
        }
        if eq11 {
            let fe = spec.joints.get_mut("fe").ok_or("joints.fe: (missing)")?;
            fe.wrist_damping_n_m_s_per_rad = pamexo_scenario::presets::WRIST_DAMPING;
            fe.wrist_stiffness_n_m_per_rad = pamexo_scenario::presets::WRIST_STIFFNESS;
        }
        compile(spec, &format!("mode 1, t_a = {ta} s")).map_err(|e| e.to_string())
    }

    /// The mode-1 run of the Fig. 21 sweep: supply = P_init = `p` bar abs, t_a = 1.5 s.
    fn p_init(&self, p: f64) -> Result<Scenario, String> {
        let mut spec = self.mode1(1.5, self.hold_time(), false)?.spec;
        spec.environment.supply_bar_abs = p;
        spec.initial.pressure_bar_abs = p;
        compile(spec, &format!("P_init = {p} bar")).map_err(|e| e.to_string())
    }

    /// The mode-2 scenario of frequency `k` (0: 0.5 Hz, 1: 5 Hz, 2: 15 Hz) with its openings.
    pub fn mode2(&self, k: usize) -> Result<Scenario, String> {
        let knobs = self.spec.reproduction.as_ref().ok_or("no [reproduction]")?;
        let (table, f, o) = knobs.mode2()[k];
        let mut spec = self.spec.clone();
        spec.valves.charge_effective_area_mm2 = Some(o.charge_effective_area_mm2);
        spec.valves.discharge_effective_area_mm2 = Some(o.discharge_effective_area_mm2);
        spec.schedule = ScheduleSpec::Mode2 {
            first: vec!["fe_ext".into(), "ru_uln".into()],
            second: vec!["fe_flex".into(), "ru_rad".into()],
            frequency_hz: f,
            cycles: MODE2_CYCLES[k],
        };
        compile(spec, &format!("mode 2 ({table})")).map_err(|e| e.to_string())
    }
}

/// An experiment group: simulations that share their inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Group {
    /// Mode 1 at the four timings, both DOFs (Figs. 17-20).
    Mode1,
    /// The P_init sweep (Fig. 21).
    PInit,
    /// Eq. (11) against Eq. (8) (Figs. 22-23).
    Eq11,
    /// Mode 2 at one frequency (index into 0.5, 5, 15 Hz; Figs. 24-26).
    Mode2(usize),
    /// The controller on both plants (Fig. 27).
    Control,
}

/// Every group, in paper order.
pub const ALL_GROUPS: [Group; 7] = [
    Group::Mode1,
    Group::PInit,
    Group::Eq11,
    Group::Mode2(0),
    Group::Mode2(1),
    Group::Mode2(2),
    Group::Control,
];

/// The groups whose results a scenario key can change: a mode-2 opening moves only its
/// frequency; the mode-1 openings and the hold move every mode-1 group (mode 2 runs its own
/// openings); anything else moves everything.
pub fn affected_groups(key: &str) -> Vec<Group> {
    let mode1 = vec![Group::Mode1, Group::PInit, Group::Eq11, Group::Control];
    match key {
        k if k.starts_with("reproduction.mode2_0p5hz.") => vec![Group::Mode2(0)],
        k if k.starts_with("reproduction.mode2_5hz.") => vec![Group::Mode2(1)],
        k if k.starts_with("reproduction.mode2_15hz.") => vec![Group::Mode2(2)],
        "schedule.hold_time_s" => vec![Group::Mode1, Group::PInit, Group::Eq11],
        k if k.starts_with("valves.") && k.ends_with("effective_area_mm2") => mode1,
        _ => ALL_GROUPS.to_vec(),
    }
}

/// Readings of one side pair (active and blocked muscle) of one mode-1 run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairReadings {
    /// Active muscle at the end of discharge (t = t_a), bar abs.
    pub active_end_discharge: f64,
    /// Active muscle at the end of re-charge (t = 2 t_a + t_hold), bar abs.
    pub active_end_charge: f64,
    /// Blocked muscle at the end of discharge, bar abs.
    pub blocked_end_discharge: f64,
    /// Blocked muscle at the end of re-charge, bar abs.
    pub blocked_end_charge: f64,
    /// The angle of largest magnitude between t = 0 and the start of re-charge, degrees.
    pub angle_extreme: f64,
    /// The angle at t = t_a, degrees.
    pub angle_at_ta: f64,
    /// Largest |F1 - F2| over the run, N.
    pub max_force_difference: f64,
    /// Largest |torque| over the run, N·m.
    pub max_torque: f64,
    /// Initial pressure of the active muscle, bar abs.
    pub p0: f64,
}

/// One mode-1 run.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode1Run {
    /// t_a, s.
    pub ta: f64,
    /// t_hold, s.
    pub hold: f64,
    /// Flexion/extension pair (fe_ext active).
    pub fe: PairReadings,
    /// Radial/ulnar pair (ru_uln active).
    pub ru: PairReadings,
    /// The trace (kept for figures only).
    pub columns: Option<Vec<Column>>,
}

/// One run of the P_init sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct PInitRun {
    /// P_init = supply, bar abs.
    pub p_init: f64,
    /// Largest radial/ulnar |F1 - F2|, N.
    pub max_force_difference: f64,
    /// Largest radial/ulnar |torque|, N·m.
    pub max_torque: f64,
    /// Radial/ulnar angle range max - min, degrees.
    pub angle_range: f64,
    /// Largest |torque| of either DOF, N·m.
    pub max_torque_any: f64,
}

/// Eq. (11) against Eq. (8) at one timing.
#[derive(Debug, Clone, PartialEq)]
pub struct Eq11Run {
    /// t_a, s.
    pub ta: f64,
    /// The hold used (lengthened until both plants settle), s.
    pub hold: f64,
    /// Whether both plants settled (|omega| < 0.1 deg/s) at both readings.
    pub settled: bool,
    /// Eq. (8): steady angle after discharge and after charge, degrees.
    pub eq8: (f64, f64),
    /// Eq. (11): the same.
    pub eq11: (f64, f64),
    /// Largest |torque| of either DOF over both plants' runs, N·m.
    pub max_torque: f64,
    /// Eq. (11) angle trace (time s, degrees), for figures.
    pub trace: Option<(Vec<f64>, Vec<f64>)>,
}

/// One mode-2 run.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode2Run {
    /// Frequency, Hz.
    pub frequency: f64,
    /// Charging and discharging openings used, mm².
    pub openings: (f64, f64),
    /// Half the peak-to-peak angle over the last full period, degrees.
    pub amplitude: f64,
    /// Largest pressure of either muscle over the last full period, bar abs.
    pub max_pressure: f64,
    /// Largest |F1 - F2| over the last full period, N.
    pub max_force_difference: f64,
    /// Mean |F1 - F2| over the samples of the last full period where both pressures lie within
    /// 0.05 bar of their limits (supply and atmosphere), N; NaN when there are none.
    pub plateau_force_difference: f64,
    /// Largest |torque| of either DOF over the last full period, N·m (the window of every
    /// mode-2 reading).
    pub max_torque: f64,
    /// Largest |torque| of either DOF over the whole run, start-up included, N·m (for the
    /// 4 N·m statement, which covers every instant of every experiment).
    pub run_max_torque: f64,
    /// Start and end of the last full period, s.
    pub last_period: (f64, f64),
    /// The trace (kept for figures only).
    pub columns: Option<Vec<Column>>,
}

/// The controller's runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlRun {
    /// Largest tracking error on the Eq. (8) plant, degrees.
    pub error_eq8: f64,
    /// The same on the Eq. (11) plant.
    pub error_eq11: f64,
    /// Largest |torque| of the muscles over both runs, N·m.
    pub max_torque: f64,
    /// The samples of both runs, for figures.
    pub samples: Option<[Vec<TrackingSample>; 2]>,
    /// For comparison (figures only): (source, Eq. 8 error, Eq. 11 error) of the other sources.
    pub others: Vec<(String, f64, f64)>,
}

/// The readings of every group.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Measurements {
    /// Mode 1, in the order of [`TIMINGS`].
    pub mode1: Vec<Mode1Run>,
    /// The P_init sweep, in the order of [`P_INIT`].
    pub p_init: Vec<PInitRun>,
    /// Eq. (11) against (8), in the order of [`TIMINGS`].
    pub eq11: Vec<Eq11Run>,
    /// Mode 2 at 0.5, 5 and 15 Hz (None until run).
    pub mode2: [Option<Mode2Run>; 3],
    /// The controller.
    pub control: Option<ControlRun>,
}

/// The result of running one group.
enum GroupResult {
    Mode1(Vec<Mode1Run>),
    PInit(Vec<PInitRun>),
    Eq11(Vec<Eq11Run>),
    Mode2(usize, Mode2Run),
    Control(ControlRun),
}

/// The torque the paper permits for passive patients, N·m (Sect. 7.4: "0 to 4 N m"); no
/// experiment may exceed it.
pub const TORQUE_LIMIT_N_M: f64 = 4.0;

impl Measurements {
    /// The largest |torque| of either DOF over the whole of each experiment that has run, N·m:
    /// (experiment, torque) for mode 1, the P_init sweep, Eq. (11) against (8), mode 2 and the
    /// controller.
    pub fn largest_torques(&self) -> Vec<(&'static str, f64)> {
        let max = |it: &mut dyn Iterator<Item = f64>| it.fold(0.0f64, f64::max);
        let mut out = Vec::new();
        if !self.mode1.is_empty() {
            let t = max(&mut self
                .mode1
                .iter()
                .map(|r| r.fe.max_torque.max(r.ru.max_torque)));
            out.push(("mode1", t));
        }
        if !self.p_init.is_empty() {
            out.push((
                "p_init",
                max(&mut self.p_init.iter().map(|r| r.max_torque_any)),
            ));
        }
        if !self.eq11.is_empty() {
            out.push(("eq11", max(&mut self.eq11.iter().map(|r| r.max_torque))));
        }
        if self.mode2.iter().any(Option::is_some) {
            let t = max(&mut self.mode2.iter().flatten().map(|r| r.run_max_torque));
            out.push(("mode2", t));
        }
        if let Some(c) = &self.control {
            out.push(("control", c.max_torque));
        }
        out
    }

    /// The largest |torque| over every experiment that has run, N·m.
    pub fn largest_torque(&self) -> f64 {
        self.largest_torques()
            .iter()
            .map(|t| t.1)
            .fold(0.0, f64::max)
    }

    /// Whether no experiment that has run exceeds [`TORQUE_LIMIT_N_M`].
    pub fn holds_torque_limit(&self) -> bool {
        self.largest_torque() <= TORQUE_LIMIT_N_M
    }

    /// Runs every group (in parallel; the result does not depend on the thread count).
    pub fn run(setup: &Setup, keep_traces: bool) -> Result<Self, String> {
        let mut m = Measurements::default();
        m.update(setup, &ALL_GROUPS, keep_traces)?;
        Ok(m)
    }

    /// Re-runs `groups` under `setup`, keeping the others.
    pub fn update(
        &mut self,
        setup: &Setup,
        groups: &[Group],
        keep_traces: bool,
    ) -> Result<(), String> {
        let results: Vec<Result<GroupResult, String>> = groups
            .par_iter()
            .map(|g| run_group(setup, *g, keep_traces))
            .collect();
        for r in results {
            match r? {
                GroupResult::Mode1(v) => self.mode1 = v,
                GroupResult::PInit(v) => self.p_init = v,
                GroupResult::Eq11(v) => self.eq11 = v,
                GroupResult::Mode2(k, v) => self.mode2[k] = Some(v),
                GroupResult::Control(v) => self.control = Some(v),
            }
        }
        Ok(())
    }
}

fn run_group(setup: &Setup, g: Group, keep: bool) -> Result<GroupResult, String> {
    Ok(match g {
        Group::Mode1 => GroupResult::Mode1(
            TIMINGS
                .iter()
                .map(|&ta| mode1_run(setup, ta, keep))
                .collect::<Result<_, _>>()?,
        ),
        Group::PInit => GroupResult::PInit(
            P_INIT
                .iter()
                .map(|&p| p_init_run(setup, p))
                .collect::<Result<_, _>>()?,
        ),
        Group::Eq11 => GroupResult::Eq11(
            TIMINGS
                .iter()
                .map(|&ta| eq11_run(setup, ta, keep))
                .collect::<Result<_, _>>()?,
        ),
        Group::Mode2(k) => GroupResult::Mode2(k, mode2_run(setup, k, keep)?),
        Group::Control => GroupResult::Control(control_run(setup, keep)?),
    })
}

/// The named column of a trace.
pub fn col<'a>(cols: &'a [Column], name: &str) -> Result<&'a [f64], String> {
    cols.iter()
        .find(|c| c.name == name)
        .map(|c| c.values.as_slice())
        .ok_or_else(|| format!("no column {name}"))
}

/// Row of the output grid at time `t`.
fn row(dt: f64, t: f64, len: usize) -> usize {
    ((t / dt).round().max(0.0) as usize).min(len - 1)
}

fn abs_max(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The value of largest magnitude (its sign kept).
fn extreme(v: &[f64]) -> f64 {
    v.iter()
        .copied()
        .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m })
}

/// The trace columns the experiments read (all of them when `keep` is set, for figures).
fn run_columns(s: &Scenario, keep: bool) -> Result<Vec<Column>, String> {
    let sim = &s.simulation;
    let trace = simulate(sim, &s.solver).map_err(|e| format!("{}: {e}", s.name))?;
    let needed = |name: &str| {
        keep || name == "time_s"
            || name.starts_with("theta_")
            || name.starts_with("omega_")
            || name.starts_with("torque_")
            || name.starts_with("force_difference_")
            || name.starts_with("p_")
    };
    Ok(trace.columns_where(&sim.model, &sim.schedule, &needed))
}

fn mode1_run(setup: &Setup, ta: f64, keep: bool) -> Result<Mode1Run, String> {
    let hold = setup.hold_time();
    let s = setup.mode1(ta, hold, false)?;
    let cols = run_columns(&s, keep)?;
    let dt = s.simulation.output_interval;
    let pair = |active: &str, blocked: &str, dof: &str| -> Result<PairReadings, String> {
        let pa = col(&cols, &format!("p_{active}_bar_abs"))?;
        let pb = col(&cols, &format!("p_{blocked}_bar_abs"))?;
        let th = col(&cols, &format!("theta_{dof}_deg"))?;
        let n = pa.len();
        let (i_dis, i_chg, i_rech) = (
            row(dt, ta, n),
            row(dt, 2.0 * ta + hold, n),
            row(dt, ta + hold, n),
        );
        Ok(PairReadings {
            active_end_discharge: pa[i_dis],
            active_end_charge: pa[i_chg],
            blocked_end_discharge: pb[i_dis],
            blocked_end_charge: pb[i_chg],
            angle_extreme: extreme(&th[..=i_rech]),
            angle_at_ta: th[i_dis],
            max_force_difference: abs_max(col(&cols, &format!("force_difference_{dof}_n"))?),
            max_torque: abs_max(col(&cols, &format!("torque_{dof}_n_m"))?),
            p0: pa[0],
        })
    };
    Ok(Mode1Run {
        ta,
        hold,
        fe: pair("fe_ext", "fe_flex", "fe")?,
        ru: pair("ru_uln", "ru_rad", "ru")?,
        columns: keep.then_some(cols),
    })
}

fn p_init_run(setup: &Setup, p: f64) -> Result<PInitRun, String> {
    let cols = run_columns(&setup.p_init(p)?, false)?;
    let th = col(&cols, "theta_ru_deg")?;
    let hi = th.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lo = th.iter().copied().fold(f64::INFINITY, f64::min);
    let t_fe = abs_max(col(&cols, "torque_fe_n_m")?);
    let t_ru = abs_max(col(&cols, "torque_ru_n_m")?);
    Ok(PInitRun {
        p_init: p,
        max_force_difference: abs_max(col(&cols, "force_difference_ru_n")?),
        max_torque: t_ru,
        angle_range: hi - lo,
        max_torque_any: t_fe.max(t_ru),
    })
}

/// Steady flexion/extension angles (after discharge, after charge) of one plant, with whether
/// |omega| < 0.1 deg/s at both readings, the largest |torque| of either DOF (N·m), and the
/// trace.
type Steady = ((f64, f64), bool, f64, Vec<f64>, Vec<f64>);

fn steady_angles(setup: &Setup, ta: f64, hold: f64, eq11: bool) -> Result<Steady, String> {
    let mut s = setup.mode1(ta, hold, eq11)?;
    // the run ends `hold` after the re-charge, so both readings get the same settling time
    s.spec.simulation.settle_time_s = s.spec.simulation.settle_time_s.max(hold);
    let s = compile(s.spec, &s.name).map_err(|e| e.to_string())?;
    let cols = run_columns(&s, false)?;
    let t = col(&cols, "time_s")?;
    let th = col(&cols, "theta_fe_deg")?;
    let w = col(&cols, "omega_fe_deg_per_s")?;
    let i_a = row(s.simulation.output_interval, ta + hold, th.len());
    let i_b = th.len() - 1;
    let settled = w[i_a].abs() < SETTLED_DEG_PER_S && w[i_b].abs() < SETTLED_DEG_PER_S;
    let torque = abs_max(col(&cols, "torque_fe_n_m")?).max(abs_max(col(&cols, "torque_ru_n_m")?));
    Ok(((th[i_a], th[i_b]), settled, torque, t.to_vec(), th.to_vec()))
}

fn eq11_run(setup: &Setup, ta: f64, keep: bool) -> Result<Eq11Run, String> {
    let mut hold = setup.hold_time();
    loop {
        let (eq8, ok8, torque8, _, _) = steady_angles(setup, ta, hold, false)?;
        let (eq11, ok11, torque11, t, th) = steady_angles(setup, ta, hold, true)?;
        let settled = ok8 && ok11;
        if settled || hold >= MAX_SETTLE_HOLD_S {
            return Ok(Eq11Run {
                ta,
                hold,
                settled,
                eq8,
                eq11,
                max_torque: torque8.max(torque11),
                trace: keep.then_some((t, th)),
            });
        }
        hold *= 2.0;
    }
}

fn mode2_run(setup: &Setup, k: usize, keep: bool) -> Result<Mode2Run, String> {
    let s = setup.mode2(k)?;
    let cols = run_columns(&s, keep)?;
    let (f, cycles) = match &s.spec.schedule {
        ScheduleSpec::Mode2 {
            frequency_hz,
            cycles,
            ..
        } => (*frequency_hz, *cycles as f64),
        _ => unreachable!("Setup::mode2 builds a mode-2 schedule"),
    };
    let dt = s.simulation.output_interval;
    let t = col(&cols, "time_s")?;
    let th = col(&cols, "theta_fe_deg")?;
    let p1 = col(&cols, "p_fe_ext_bar_abs")?;
    let p2 = col(&cols, "p_fe_flex_bar_abs")?;
    let df = col(&cols, "force_difference_fe_n")?;
    let t_end = cycles / f;
    let (i0, i1) = (row(dt, t_end - 1.0 / f, t.len()), row(dt, t_end, t.len()));
    let w = &th[i0..i1];
    let hi = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lo = w.iter().copied().fold(f64::INFINITY, f64::min);
    let env = &s.spec.environment;
    let (supply, atm) = (env.supply_bar_abs, env.atmosphere_bar_abs);
    let near = |p: f64, limit: f64| (p - limit).abs() <= 0.05;
    let plateau: Vec<f64> = (i0..i1)
        .filter(|&i| {
            (near(p1[i], supply) && near(p2[i], atm)) || (near(p1[i], atm) && near(p2[i], supply))
        })
        .map(|i| df[i].abs())
        .collect();
    let plateau_force_difference = if plateau.is_empty() {
        f64::NAN
    } else {
        plateau.iter().sum::<f64>() / plateau.len() as f64
    };
    let v = &s.spec.valves;
    Ok(Mode2Run {
        frequency: f,
        openings: (
            v.charge_effective_area_mm2.unwrap_or(f64::NAN),
            v.discharge_effective_area_mm2.unwrap_or(f64::NAN),
        ),
        amplitude: 0.5 * (hi - lo),
        max_pressure: p1[i0..i1]
            .iter()
            .chain(&p2[i0..i1])
            .copied()
            .fold(0.0, f64::max),
        max_force_difference: abs_max(&df[i0..i1]),
        plateau_force_difference,
        max_torque: abs_max(&col(&cols, "torque_fe_n_m")?[i0..i1])
            .max(abs_max(&col(&cols, "torque_ru_n_m")?[i0..i1])),
        run_max_torque: abs_max(col(&cols, "torque_fe_n_m")?)
            .max(abs_max(col(&cols, "torque_ru_n_m")?)),
        last_period: (t_end - 1.0 / f, t_end),
        columns: keep.then_some(cols),
    })
}

/// The reference of Fig. 27: 10 degrees in 2 s, minimum jerk.
pub fn control_reference() -> MinimumJerk {
    MinimumJerk {
        amplitude: 10f64.to_radians(),
        duration: 2.0,
    }
}

/// The other pressure sources the report compares (the run's own is the setup's).
pub fn other_sources() -> [PressureSource; 2] {
    [
        PressureSource::Ideal,
        PressureSource::OnOff {
            band: 5e3,
            period: 1e-3,
        },
    ]
}

fn control_run(setup: &Setup, keep: bool) -> Result<ControlRun, String> {
    let reference = control_reference();
    let a = tracking(setup, false, setup.control_source, reference)?;
    let b = tracking(setup, true, setup.control_source, reference)?;
    let mut others = Vec::new();
    if keep {
        for source in other_sources() {
            others.push((
                source_label(source),
                largest_error(&tracking(setup, false, source, reference)?),
                largest_error(&tracking(setup, true, source, reference)?),
            ));
        }
    }
    let torque = a
        .iter()
        .chain(&b)
        .fold(0.0f64, |m, s| m.max(s.torque.abs()));
    Ok(ControlRun {
        error_eq8: largest_error(&a),
        error_eq11: largest_error(&b),
        max_torque: torque,
        samples: keep.then_some([a, b]),
        others,
    })
}

/// The controller of Fig. 27 on the flexion/extension DOF of the Eq. (8) or Eq. (11) plant,
/// 3 s sampled every 1 ms.
fn tracking(
    setup: &Setup,
    eq11: bool,
    source: PressureSource,
    reference: MinimumJerk,
) -> Result<Vec<TrackingSample>, String> {
    let s = setup.mode1(1.5, setup.hold_time(), eq11)?;
    let m = &s.simulation.model;
    let dof = m.dof_index("fe").ok_or("no fe DOF")?;
    let ag = m.muscle_index("fe_ext").ok_or("no fe_ext")?;
    let an = m.muscle_index("fe_flex").ok_or("no fe_flex")?;
    let j = &m.joints()[dof];
    let c = Controller::pole_placement(
        j.inertia,
        j.damping + j.wrist_damping,
        setup.control_bandwidth,
        source,
    );
    track(m, dof, ag, an, c, reference, 3.0, 1e-3).map_err(|e| e.to_string())
}

/// Largest |theta_d - theta| of a tracking run, degrees.
fn largest_error(samples: &[TrackingSample]) -> f64 {
    samples
        .iter()
        .map(|s| (s.reference - s.angle).abs())
        .fold(0.0, f64::max)
        .to_degrees()
}

/// A pressure source in words.
pub fn source_label(source: PressureSource) -> String {
    match source {
        PressureSource::Ideal => "an ideal pressure source".to_string(),
        PressureSource::Lag { tau } => format!("a first-order pressure lag, tau = {} ms", tau * 1e3),
        PressureSource::OnOff { band, period } => format!(
            "the agonist's own on/off valve through the orifice model (hysteresis ±{} mbar, switched every {} ms, the mode-1 openings)",
            band / 100.0,
            period * 1e3
        ),
    }
}

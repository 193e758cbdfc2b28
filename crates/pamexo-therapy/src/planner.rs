//! `pamexo plan`: a therapist's request (a DOF and direction, a target angle with tolerance,
//! optionally a torque to hold or repetitions at a frequency) becomes ranked settings of mode 1
//! (P_init, t_a, t_hold) or mode 2 (frequency, P_init). Every candidate is simulated on the
//! `wrist-paper` plant with the patient's wrist (Eq. 11); none is guessed.

use crate::error::{parse_toml, read_arg, Check, TherapyError};
use crate::profile::Profile;
use crate::DEVICE_FORCE_LIMIT_N;
use pamexo_scenario::{parse, presets, set_raw, set_value, Scenario};
use pamexo_sim::simulate;
use serde::Deserialize;

/// A direction of motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// theta_fe < 0.
    Flexion,
    /// theta_fe > 0.
    Extension,
    /// theta_ru < 0.
    Radial,
    /// theta_ru > 0.
    Ulnar,
}

impl Direction {
    /// DOF name and sign of theta in this direction.
    pub fn dof(self) -> (&'static str, f64) {
        match self {
            Direction::Flexion => ("fe", -1.0),
            Direction::Extension => ("fe", 1.0),
            Direction::Radial => ("ru", -1.0),
            Direction::Ulnar => ("ru", 1.0),
        }
    }

    /// (muscle that pulls towards this direction, its antagonist). Mode 1 exhausts the
    /// antagonist (the paper: discharging the upper muscle moves the wrist towards the blocked one).
    pub fn muscles(self) -> (&'static str, &'static str) {
        match self {
            Direction::Flexion => ("fe_flex", "fe_ext"),
            Direction::Extension => ("fe_ext", "fe_flex"),
            Direction::Radial => ("ru_rad", "ru_uln"),
            Direction::Ulnar => ("ru_uln", "ru_rad"),
        }
    }

    /// The joint angle (theta of [`Direction::dof`], rad, the sign convention of traces and
    /// summaries: extension and ulnar deviation positive) of a motion of `magnitude` (rad) in
    /// this direction.
    pub fn signed(self, magnitude: f64) -> f64 {
        self.dof().1 * magnitude
    }

    /// The motion in words: "flexion", "extension", "radial deviation", "ulnar deviation".
    pub fn motion(self) -> &'static str {
        match self {
            Direction::Flexion => "flexion",
            Direction::Extension => "extension",
            Direction::Radial => "radial deviation",
            Direction::Ulnar => "ulnar deviation",
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Flexion => "flexion",
            Direction::Extension => "extension",
            Direction::Radial => "radial",
            Direction::Ulnar => "ulnar",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RequestFile {
    request: RequestSpec,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RequestSpec {
    direction: Direction,
    angle_deg: f64,
    #[serde(default = "one")]
    tolerance_deg: f64,
    hold_torque_n_m: Option<f64>,
    #[serde(default = "tau_tol")]
    hold_torque_tolerance_n_m: f64,
    repetitions: Option<u32>,
    frequency_hz: Option<f64>,
}

fn one() -> f64 {
    1.0
}
fn tau_tol() -> f64 {
    0.05
}

/// A checked request.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Direction.
    pub direction: Direction,
    /// Target angle magnitude, rad.
    pub angle: f64,
    /// Tolerance, rad.
    pub tolerance: f64,
    /// Torque to hold at the target, N·m.
    pub hold_torque: Option<f64>,
    /// Its tolerance, N·m.
    pub hold_torque_tolerance: f64,
    /// Repetitions (mode 2 cycles or mode 1 repeats).
    pub repetitions: Option<u32>,
    /// Frequency of repetitions, Hz (mode 2).
    pub frequency: Option<f64>,
}

/// The shipped example request.
pub const EXAMPLE_REQUEST: &str = include_str!("../profiles/request-flexion-5deg.toml");

impl Request {
    /// Parses and checks a request `[request]` table.
    pub fn parse(text: &str, origin: &str) -> Result<Self, TherapyError> {
        let f: RequestFile = parse_toml(text, origin)?;
        Self::from_spec(f.request, origin, "request")
    }

    fn from_spec(r: RequestSpec, origin: &str, prefix: &str) -> Result<Self, TherapyError> {
        let c = Check { origin };
        let k = |n: &str| format!("{prefix}.{n}");
        Ok(Request {
            direction: r.direction,
            angle: c
                .range(&k("angle_deg"), r.angle_deg, 0.0, false, 90.0, "degrees")?
                .to_radians(),
            tolerance: c
                .range(
                    &k("tolerance_deg"),
                    r.tolerance_deg,
                    0.0,
                    false,
                    10.0,
                    "degrees",
                )?
                .to_radians(),
            hold_torque: r
                .hold_torque_n_m
                .map(|t| c.range(&k("hold_torque_n_m"), t, 0.0, false, 4.0, "N m"))
                .transpose()?,
            hold_torque_tolerance: c.range(
                &k("hold_torque_tolerance_n_m"),
                r.hold_torque_tolerance_n_m,
                0.0,
                false,
                1.0,
                "N m",
            )?,
            repetitions: match r.repetitions {
                Some(0) => return Err(c.err(&k("repetitions"), 0, "must lie in [1, 1000]")),
                Some(n) if n > 1000 => {
                    return Err(c.err(&k("repetitions"), n, "must lie in [1, 1000]"))
                }
                n => n,
            },
            frequency: r
                .frequency_hz
                .map(|f| c.range(&k("frequency_hz"), f, 0.0, false, 20.0, "Hz"))
                .transpose()?,
        })
    }

    /// Loads a request from a file or `example` (the shipped one).
    pub fn load(arg: &str) -> Result<Self, TherapyError> {
        let (text, origin, _) = read_arg(
            arg,
            |a| (a == "example").then_some(EXAMPLE_REQUEST),
            "`example` for the shipped request",
        )?;
        Request::parse(&text, &origin)
    }
}

/// Settings of one plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Settings {
    /// Mode 1: the antagonist exhausts for t_a, blocks for t_hold, re-charges for t_a.
    Mode1 {
        /// P_init = supply, Pa abs.
        p_init: f64,
        /// t_a, s.
        actuation: f64,
        /// t_hold, s.
        hold: f64,
    },
    /// Mode 2: agonist charges while the antagonist exhausts, swapping every half period.
    Mode2 {
        /// P_init = supply, Pa abs.
        p_init: f64,
        /// Hz.
        frequency: f64,
        /// Cycles.
        cycles: u32,
    },
    /// The PD controller with acceleration feedforward (`pamexo_sim::control`) tracking a
    /// minimum-jerk move: the agonist's valve by the sampled hysteresis law, the antagonist
    /// vented. A session exercise, not a plan.
    Track {
        /// Supply, Pa abs.
        p_init: f64,
        /// Size of the move, rad (towards the exercise's direction).
        amplitude: f64,
        /// Duration of the move, s.
        duration: f64,
        /// Hold at the target after it, s.
        hold: f64,
        /// Closed-loop bandwidth of the pole placement, rad/s.
        bandwidth: f64,
        /// Hysteresis half-band of the agonist's valve, Pa.
        band: f64,
    },
}

impl Settings {
    /// P_init, Pa abs.
    pub fn p_init(&self) -> f64 {
        match *self {
            Settings::Mode1 { p_init, .. }
            | Settings::Mode2 { p_init, .. }
            | Settings::Track { p_init, .. } => p_init,
        }
    }

    /// Length of the mode's valve schedule, s: 2 t_a + t_hold (mode 1), cycles / f (mode 2).
    pub fn schedule_length(&self) -> f64 {
        match *self {
            Settings::Mode1 {
                actuation, hold, ..
            } => 2.0 * actuation + hold,
            Settings::Mode2 {
                frequency, cycles, ..
            } => cycles as f64 / frequency,
            Settings::Track { duration, hold, .. } => duration + hold,
        }
    }

    /// An instant inside each phase of one repetition after a pre-charge of `precharge` s, s
    /// from the repetition's start: the middle of the pre-charge, of the actuation, of the hold
    /// and of the return (mode 1; a mode-2 or tracking move's first, middle and last third), and
    /// 0.1 s into the rest. Fault campaigns inject at these.
    pub fn phases(&self, precharge: f64) -> [(&'static str, f64); 5] {
        let (a, h, r) = match *self {
            Settings::Mode1 {
                actuation, hold, ..
            } => (actuation, hold, actuation),
            _ => {
                let third = self.schedule_length() / 3.0;
                (third, third, third)
            }
        };
        [
            ("pre-charge", 0.5 * precharge),
            ("actuation", precharge + 0.5 * a),
            ("hold", precharge + a + 0.5 * h),
            ("return", precharge + a + h + 0.5 * r),
            ("rest", precharge + a + h + r + 0.1),
        ]
    }

    /// One line for tables.
    pub fn describe(&self) -> String {
        match *self {
            Settings::Mode1 {
                p_init,
                actuation,
                hold,
            } => format!(
                "mode 1: P_init {:.1} bar, t_a {actuation} s, t_hold {hold} s",
                p_init / 1e5
            ),
            Settings::Mode2 {
                p_init,
                frequency,
                cycles,
            } => format!(
                "mode 2: P_init {:.1} bar, {frequency} Hz, {cycles} cycles",
                p_init / 1e5
            ),
            Settings::Track {
                p_init,
                amplitude,
                duration,
                hold,
                bandwidth,
                band,
            } => format!(
                "PD tracking: {:.1} degrees in {duration} s, hold {hold} s; supply {:.1} bar, bandwidth {bandwidth} rad/s, valve band ±{:.3} bar",
                amplitude.to_degrees(),
                p_init / 1e5,
                band / 1e5
            ),
        }
    }
}

/// What a simulated candidate does.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Largest angle in the requested direction, rad (signed: positive is towards the target).
    pub peak_angle: f64,
    /// Largest |torque| of the muscles on any DOF, N·m.
    pub peak_torque: f64,
    /// Torque at the end of the hold (mode 1), N·m.
    pub hold_torque: f64,
    /// Largest muscle pressure, Pa abs.
    pub peak_pressure: f64,
    /// Largest muscle force, N.
    pub peak_force: f64,
    /// Largest |angular rate|, rad/s.
    pub peak_speed: f64,
    /// First time within tolerance of the target, s.
    pub time_to_target: Option<f64>,
    /// Air charged into the muscles, g.
    pub air_used: f64,
    /// Range reached per DOF (min, max), rad.
    pub range: [(f64, f64); 2],
}

/// A plan: settings and their simulated prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Settings.
    pub settings: Settings,
    /// Prediction.
    pub prediction: Prediction,
    /// Ranking score (lower is better).
    pub score: f64,
}

/// The planner's answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    /// Ranked feasible plans, best first.
    Plans(Vec<Plan>),
    /// No candidate reaches the target within every limit.
    Infeasible {
        /// Why, in words: which limit binds and what is reachable.
        reason: String,
        /// The closest candidate within every limit, if any.
        closest: Option<Plan>,
    },
}

/// Index of the DOF of a direction (0 fe, 1 ru).
fn dof_index(d: Direction) -> usize {
    usize::from(d.dof().0 == "ru")
}

/// The scenario text of a candidate on the patient's plant.
pub fn scenario_text(
    profile: &Profile,
    direction: Direction,
    settings: &Settings,
) -> Result<String, String> {
    let (agonist, antagonist) = direction.muscles();
    let mut text = match settings {
        Settings::Mode1 { .. } | Settings::Track { .. } => presets::base().to_string(),
        Settings::Mode2 { .. } => {
            presets::apply_variant(presets::base(), "wrist-paper-mode2-0.5hz")
                .ok_or("no mode-2 variant")?
        }
    };
    text = crate::profile::patient_scenario(&text, profile)?;
    text = set_value(
        &text,
        "safety.relief_pressure_bar_abs",
        profile.max_pressure / 1e5,
        Some("patient profile: relief valves at the largest pressure"),
    )?;
    let p = settings.p_init() / 1e5;
    text = set_value(
        &text,
        "environment.supply_bar_abs",
        p,
        Some("plan: supply = P_init"),
    )?;
    text = set_value(&text, "initial.pressure_bar_abs", p, Some("plan: P_init"))?;
    match *settings {
        Settings::Mode1 {
            actuation, hold, ..
        } => {
            text = set_raw(
                &text,
                "schedule.active",
                &format!("[\"{antagonist}\"]"),
                Some("plan: the antagonist vents"),
            )?;
            text = set_value(&text, "schedule.actuation_time_s", actuation, Some("plan"))?;
            text = set_value(&text, "schedule.hold_time_s", hold, Some("plan"))?;
        }
        Settings::Mode2 {
            frequency, cycles, ..
        } => {
            text = set_raw(
                &text,
                "schedule.first",
                &format!("[\"{agonist}\"]"),
                Some("plan"),
            )?;
            text = set_raw(
                &text,
                "schedule.second",
                &format!("[\"{antagonist}\"]"),
                Some("plan"),
            )?;
            text = set_value(&text, "schedule.frequency_hz", frequency, Some("plan"))?;
            text = set_raw(&text, "schedule.cycles", &cycles.to_string(), Some("plan"))?;
        }
        // the session's controller makes the valve commands: the schedule is not used
        Settings::Track { .. } => {}
    }
    Ok(text)
}

/// Simulates a candidate.
pub fn predict(
    profile: &Profile,
    request: &Request,
    settings: &Settings,
) -> Result<Prediction, String> {
    let text = scenario_text(profile, request.direction, settings)?;
    let s: Scenario = parse(&text, "plan").map_err(|e| e.to_string())?;
    let sim = &s.simulation;
    let trace = simulate(sim, &s.solver).map_err(|e| e.to_string())?;
    let cols = trace.columns(&sim.model, &sim.schedule);
    let get = |n: &str| {
        cols.iter()
            .find(|c| c.name == n)
            .map(|c| c.values.as_slice())
            .ok_or_else(|| format!("no column {n}"))
    };
    let (dof, sign) = request.direction.dof();
    let th = get(&format!("theta_{dof}_deg"))?;
    let t = get("time_s")?;
    let mut p = Prediction {
        peak_angle: f64::NEG_INFINITY,
        peak_torque: 0.0,
        hold_torque: 0.0,
        peak_pressure: 0.0,
        peak_force: 0.0,
        peak_speed: 0.0,
        time_to_target: None,
        air_used: 0.0,
        range: [(0.0, 0.0); 2],
    };
    for (i, &a) in th.iter().enumerate() {
        let s = sign * a.to_radians();
        p.peak_angle = p.peak_angle.max(s);
        if p.time_to_target.is_none() && s >= request.angle - request.tolerance {
            p.time_to_target = Some(t[i]);
        }
    }
    for (k, d) in ["fe", "ru"].iter().enumerate() {
        let v = get(&format!("theta_{d}_deg"))?;
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min).to_radians();
        let hi = v
            .iter()
            .cloned()
            .fold(f64::NEG_INFINITY, f64::max)
            .to_radians();
        p.range[k] = (lo, hi);
        let w = get(&format!("omega_{d}_deg_per_s"))?;
        p.peak_speed = p
            .peak_speed
            .max(w.iter().fold(0.0f64, |m, x| m.max(x.abs())).to_radians());
        let tq = get(&format!("torque_{d}_n_m"))?;
        p.peak_torque = p
            .peak_torque
            .max(tq.iter().fold(0.0f64, |m, x| m.max(x.abs())));
    }
    if let Settings::Mode1 {
        actuation, hold, ..
    } = *settings
    {
        let tq = get(&format!("torque_{dof}_n_m"))?;
        let i = ((actuation + hold) / sim.output_interval).round() as usize;
        p.hold_torque = tq[i.min(tq.len() - 1)].abs();
    }
    let dt = sim.output_interval;
    for m in sim.model.muscles() {
        let pr = get(&format!("p_{}_bar_abs", m.name))?;
        p.peak_pressure = p
            .peak_pressure
            .max(pr.iter().cloned().fold(0.0, f64::max) * 1e5);
        let f = get(&format!("force_{}_n", m.name))?;
        p.peak_force = p.peak_force.max(f.iter().cloned().fold(0.0, f64::max));
        let md = get(&format!("mdot_{}_g_per_s", m.name))?;
        p.air_used += md.iter().filter(|v| **v > 0.0).sum::<f64>() * dt * m.count;
    }
    Ok(p)
}

/// The limits a prediction breaks, in words (empty: none).
pub fn breaches(profile: &Profile, p: &Prediction) -> Vec<String> {
    let mut out = Vec::new();
    let torque_cap = (1.0 - crate::TORQUE_GUARD) * profile.torque_limit;
    if p.peak_torque > torque_cap {
        out.push(format!(
            "torque {:.3} N m > {:.3} N m ({:.0} % of the limit {:.2} N m)",
            p.peak_torque,
            torque_cap,
            100.0 * (1.0 - crate::TORQUE_GUARD),
            profile.torque_limit
        ));
    }
    for (k, name) in [(0, ("flexion", "extension")), (1, ("radial", "ulnar"))] {
        let (lo, hi) = profile.range[k];
        if p.range[k].0 < lo {
            out.push(format!(
                "{} {:.1} deg > permitted {:.1} deg",
                name.0,
                -p.range[k].0.to_degrees(),
                -lo.to_degrees()
            ));
        }
        if p.range[k].1 > hi {
            out.push(format!(
                "{} {:.1} deg > permitted {:.1} deg",
                name.1,
                p.range[k].1.to_degrees(),
                hi.to_degrees()
            ));
        }
    }
    if p.peak_speed > profile.max_speed {
        out.push(format!(
            "speed {:.1} deg/s > limit {:.1} deg/s",
            p.peak_speed.to_degrees(),
            profile.max_speed.to_degrees()
        ));
    }
    if p.peak_pressure > profile.max_pressure + crate::PRESSURE_MARGIN_PA {
        out.push(format!(
            "pressure {:.2} bar > limit {:.2} bar",
            p.peak_pressure / 1e5,
            profile.max_pressure / 1e5
        ));
    }
    if p.peak_force > DEVICE_FORCE_LIMIT_N {
        out.push(format!(
            "muscle force {:.0} N > the device's {DEVICE_FORCE_LIMIT_N} N",
            p.peak_force
        ));
    }
    out
}

fn candidates(profile: &Profile, request: &Request) -> Vec<Settings> {
    let mut v = Vec::new();
    let p_max = profile.max_pressure / 1e5;
    let pressures: Vec<f64> = (0..)
        .map(|i| 2.0 + 0.5 * i as f64)
        .take_while(|p| *p <= p_max + 1e-9)
        .collect();
    let hold = if request.hold_torque.is_some() {
        2.0
    } else {
        1.0
    };
    if request.frequency.is_none() {
        for &p in &pressures {
            for ta in [0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0] {
                v.push(Settings::Mode1 {
                    p_init: p * 1e5,
                    actuation: ta,
                    hold,
                });
            }
        }
    }
    if request.frequency.is_some() || request.repetitions.unwrap_or(1) > 1 {
        let freqs = match request.frequency {
            Some(f) => vec![f],
            None => vec![0.25, 0.5, 1.0],
        };
        for &p in &pressures {
            for &f in &freqs {
                v.push(Settings::Mode2 {
                    p_init: p * 1e5,
                    frequency: f,
                    cycles: request.repetitions.unwrap_or(3),
                });
            }
        }
    }
    v
}

fn score(request: &Request, p: &Prediction) -> f64 {
    let mut s = (p.peak_angle - request.angle).abs() / request.tolerance;
    if let Some(h) = request.hold_torque {
        s += (p.hold_torque - h).abs() / request.hold_torque_tolerance;
    }
    s + 0.01 * p.air_used + 0.05 * p.time_to_target.unwrap_or(10.0)
}

/// Plans a request for a profile: at most `keep` ranked plans, each within the limits on the
/// model alone (see [`plan_with`] for plans that must also pass a supervised run).
pub fn plan(profile: &Profile, request: &Request, keep: usize) -> Result<Answer, TherapyError> {
    plan_with(profile, request, keep, &|_| Ok(()))
}

/// Plans a request for a profile: at most `keep` ranked plans that are within the limits and
/// that `verify` accepts (`pamexo_therapy::preflight::plan` verifies each through the
/// supervisor on the simulated plant). A plan that `verify` refuses is dropped and counted as
/// a binding cause.
pub fn plan_with(
    profile: &Profile,
    request: &Request,
    keep: usize,
    verify: &dyn Fn(&Settings) -> Result<(), String>,
) -> Result<Answer, TherapyError> {
    let (lo, hi) = profile.range[dof_index(request.direction)];
    let permitted = if request.direction.dof().1 < 0.0 {
        -lo
    } else {
        hi
    };
    if request.angle > permitted {
        return Err(TherapyError::Input(crate::error::InputError::Field {
            origin: "request".into(),
            key: "request.angle_deg".into(),
            value: format!("{:.1}", request.angle.to_degrees()),
            allowed: format!(
                "must not exceed the patient's permitted {} of {:.1} degrees",
                request.direction.name(),
                permitted.to_degrees()
            ),
        }));
    }
    let mut feasible = Vec::new();
    let mut within_limits = Vec::new();
    let mut blocked_by: std::collections::BTreeMap<String, usize> = Default::default();
    // the largest angle any candidate reaches, within the limits or not: the plant's capacity
    let mut capacity = f64::NEG_INFINITY;
    for settings in candidates(profile, request) {
        let prediction = predict(profile, request, &settings).map_err(TherapyError::Run)?;
        capacity = capacity.max(prediction.peak_angle);
        let broken = breaches(profile, &prediction);
        let reached = (prediction.peak_angle - request.angle).abs() <= request.tolerance;
        let torque_ok = request
            .hold_torque
            .is_none_or(|h| (prediction.hold_torque - h).abs() <= request.hold_torque_tolerance);
        let plan = Plan {
            score: score(request, &prediction),
            settings,
            prediction,
        };
        if broken.is_empty() {
            if reached && torque_ok {
                feasible.push(plan);
            } else {
                within_limits.push(plan);
            }
        } else if reached {
            for b in broken {
                let kind = b.split_whitespace().next().unwrap_or("").to_string();
                *blocked_by.entry(kind).or_default() += 1;
            }
        }
    }
    feasible.sort_by(|a, b| a.score.total_cmp(&b.score));
    let mut refused = None;
    let mut kept = Vec::new();
    for plan in feasible {
        if kept.len() >= keep {
            break;
        }
        match verify(&plan.settings) {
            Ok(()) => kept.push(plan),
            Err(why) => {
                *blocked_by
                    .entry("the supervisor's stopping check".into())
                    .or_default() += 1;
                refused.get_or_insert(format!("{}: {why}", plan.settings.describe()));
            }
        }
    }
    if !kept.is_empty() {
        return Ok(Answer::Plans(kept));
    }
    within_limits.sort_by(|a, b| a.score.total_cmp(&b.score));
    let closest = within_limits.first().cloned();
    let mut reason = match &closest {
        Some(c) => format!(
            "no setting reaches {:.1} ± {:.1} degrees of {}{} within the limits; the closest within every limit reaches {:.2} degrees{} ({})",
            request.angle.to_degrees(),
            request.tolerance.to_degrees(),
            request.direction.motion(),
            request.hold_torque.map_or(String::new(), |h| format!(" holding {h:.2} N m")),
            c.prediction.peak_angle.to_degrees(),
            if request.hold_torque.is_some() { format!(", holding {:.2} N m", c.prediction.hold_torque) } else { String::new() },
            c.settings.describe()
        ),
        None => "every candidate breaks a limit".into(),
    };
    if !blocked_by.is_empty() {
        let list: Vec<String> = blocked_by
            .iter()
            .map(|(k, n)| format!("{k} ({n} settings)"))
            .collect();
        reason.push_str(&format!(
            "; the binding cause is a limit: settings that reach the target break {}",
            list.join(", ")
        ));
    } else if capacity < request.angle - request.tolerance {
        reason.push_str(&format!(
            "; the binding cause is the plant's capacity, not a limit: no setting reaches the target even outside the limits (the largest angle any setting reaches on this wrist is {:.2} degrees)",
            capacity.to_degrees()
        ));
    }
    if let Some(r) = refused {
        reason.push_str(&format!("; the best refused: {r}"));
    }
    if let Some(h) = request.hold_torque {
        let dof = dof_index(request.direction);
        let angle = request.direction.signed(request.angle);
        reason.push_str(&format!(
            "; at rest the wrist's elastic moment is {:.2} N m at the target, against the {h:.2} N m asked",
            profile.elastic_moment(dof, angle)
        ));
    }
    Ok(Answer::Infeasible { reason, closest })
}

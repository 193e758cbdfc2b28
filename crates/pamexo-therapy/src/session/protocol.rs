//! Protocol files (TOML): `[session]` (the profile, period, pacing, pre-charge and settle),
//! `[[exercise]]` (a planned `request`, `mode1`, `mode2` or `track`) and `[[fault]]` (injected
//! faults of the simulated plant), each value checked against its range and refused with its key.

use super::*;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ProtocolFile {
    session: SessionSpec,
    #[serde(default)]
    exercise: Vec<ExerciseSpec>,
    #[serde(default)]
    fault: Vec<FaultSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SessionSpec {
    profile: String,
    #[serde(default = "period")]
    period_ms: f64,
    #[serde(default = "fast")]
    pacing: Pacing,
    #[serde(default = "precharge")]
    precharge_s: f64,
    #[serde(default = "settle")]
    settle_s: f64,
}

pub(super) fn period() -> f64 {
    1.0
}

pub(super) fn fast() -> Pacing {
    Pacing::Fast
}

pub(super) fn precharge() -> f64 {
    2.0
}

pub(super) fn settle() -> f64 {
    1.0
}

/// How fast a session runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// As fast as the machine can.
    Fast,
    /// One period of plant time per period of wall time.
    Realtime,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ExerciseSpec {
    #[serde(default)]
    name: String,
    request: Option<toml::Value>,
    mode1: Option<Mode1Spec>,
    mode2: Option<Mode2Spec>,
    track: Option<TrackSpec>,
    #[serde(default = "one_rep")]
    repetitions: u32,
    #[serde(default)]
    rest_s: f64,
}

pub(super) fn one_rep() -> u32 {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Mode1Spec {
    direction: Direction,
    p_init_bar_abs: f64,
    actuation_time_s: f64,
    hold_time_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Mode2Spec {
    direction: Direction,
    p_init_bar_abs: f64,
    frequency_hz: f64,
    cycles: u32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TrackSpec {
    direction: Direction,
    p_init_bar_abs: f64,
    amplitude_deg: f64,
    duration_s: f64,
    #[serde(default = "one_s")]
    hold_s: f64,
    #[serde(default = "bandwidth")]
    bandwidth_rad_s: f64,
    #[serde(default = "band")]
    band_bar: f64,
}

pub(super) fn one_s() -> f64 {
    1.0
}

pub(super) fn bandwidth() -> f64 {
    15.0
}

pub(super) fn band() -> f64 {
    0.02
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FaultSpec {
    kind: String,
    at_s: f64,
    muscle: Option<String>,
    dof: Option<String>,
    supply_bar_abs: Option<f64>,
    leak_area_mm2: Option<f64>,
    torque_n_m: Option<f64>,
    duration_s: Option<f64>,
}

/// The checked settings of a tracking exercise.
pub(super) fn track_settings(
    c: &Check,
    key: &dyn Fn(&str) -> String,
    t: &TrackSpec,
    p_max: f64,
) -> Result<Settings, TherapyError> {
    Ok(Settings::Track {
        p_init: p_init(c, &key("track.p_init_bar_abs"), t.p_init_bar_abs, p_max)?,
        amplitude: c
            .range(
                &key("track.amplitude_deg"),
                t.amplitude_deg,
                0.0,
                false,
                60.0,
                "degrees",
            )?
            .to_radians(),
        duration: c.range(
            &key("track.duration_s"),
            t.duration_s,
            0.05,
            true,
            60.0,
            "s",
        )?,
        hold: c.range(&key("track.hold_s"), t.hold_s, 0.0, true, 600.0, "s")?,
        bandwidth: c.range(
            &key("track.bandwidth_rad_s"),
            t.bandwidth_rad_s,
            0.0,
            false,
            200.0,
            "rad/s",
        )?,
        band: c.range(&key("track.band_bar"), t.band_bar, 0.0, true, 1.0, "bar")? * 1e5,
    })
}

/// One exercise, resolved to settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Exercise {
    /// Name.
    pub name: String,
    /// Direction.
    pub direction: Direction,
    /// Settings (planned or given).
    pub settings: Settings,
    /// Repetitions.
    pub repetitions: u32,
    /// Rest after each repetition, s.
    pub rest: f64,
}

/// A checked protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    /// The patient.
    pub profile: Profile,
    /// Supervisor period, s.
    pub period: f64,
    /// Pacing.
    pub pacing: Pacing,
    /// Pre-charge time per repetition, s.
    pub precharge: f64,
    /// Time simulated after the last exercise or a trip, s.
    pub settle: f64,
    /// Exercises in order.
    pub exercises: Vec<Exercise>,
    /// Faults to inject.
    pub faults: Vec<Fault>,
}

/// The protocol's patient profile: `session.profile` beside the protocol file, else a built-in
/// profile or a path.
pub(super) fn session_profile(
    c: &Check,
    s: &SessionSpec,
    base_dir: Option<&std::path::Path>,
) -> Result<Profile, TherapyError> {
    match base_dir.map(|d| d.join(&s.profile)).filter(|p| p.exists()) {
        Some(p) => Profile::load(&p.to_string_lossy()),
        None => Profile::load(&s.profile).map_err(|e| match e {
            TherapyError::Input(crate::error::InputError::Read { message, .. }) => {
                c.err("session.profile", format!("{:?}", s.profile), message)
            }
            other => other,
        }),
    }
}

/// Checks `[[exercise]]` number `j` (0-based) for `profile`'s patient.
pub(super) fn exercise(
    c: &Check,
    profile: &Profile,
    (j, e): (usize, &ExerciseSpec),
    origin: &str,
) -> Result<Exercise, TherapyError> {
    let key = |k: &str| format!("exercise[{j}].{k}");
    let given = [
        e.request.is_some(),
        e.mode1.is_some(),
        e.mode2.is_some(),
        e.track.is_some(),
    ]
    .iter()
    .filter(|b| **b)
    .count();
    if given != 1 {
        return Err(c.err(
            &format!("exercise[{j}]"),
            format!("{given} of request/mode1/mode2/track"),
            "each exercise needs exactly one of `request`, `mode1`, `mode2` or `track`",
        ));
    }
    if e.repetitions == 0 || e.repetitions > 1000 {
        return Err(c.err(&key("repetitions"), e.repetitions, "must lie in [1, 1000]"));
    }
    let rest = c.range(&key("rest_s"), e.rest_s, 0.0, true, 600.0, "s")?;
    let (direction, settings) = exercise_settings(c, profile, (j, e), origin)?;
    Ok(Exercise {
        name: if e.name.is_empty() {
            format!("exercise {}", j + 1)
        } else {
            e.name.clone()
        },
        direction,
        settings,
        repetitions: e.repetitions,
        rest,
    })
}

/// An exercise's direction and settings: planned from its `request`, or given as `mode1`,
/// `mode2` or `track` (each checked against the patient's maximum pressure).
pub(super) fn exercise_settings(
    c: &Check,
    profile: &Profile,
    (j, e): (usize, &ExerciseSpec),
    origin: &str,
) -> Result<(Direction, Settings), TherapyError> {
    let key = |k: &str| format!("exercise[{j}].{k}");
    let p_max = profile.max_pressure / 1e5;
    let chosen = if let Some(r) = &e.request {
        let body = toml::to_string(r)
            .map_err(|x| c.err(&key("request"), "(the request table)", x.to_string()))?;
        let text = format!("[request]\n{body}");
        // the request as the file gave it, on one line
        let given = format!("{{ {} }}", body.trim().replace('\n', ", "));
        let request = Request::parse(&text, &format!("{origin}: {}", key("request")))?;
        match plan(profile, &request, 1)? {
            Answer::Plans(p) => (request.direction, p[0].settings),
            Answer::Infeasible { reason, .. } => {
                return Err(c.err(
                    &key("request"),
                    given,
                    format!("cannot be planned for this patient: {reason}"),
                ))
            }
        }
    } else if let Some(m) = &e.mode1 {
        (
            m.direction,
            Settings::Mode1 {
                p_init: p_init(c, &key("mode1.p_init_bar_abs"), m.p_init_bar_abs, p_max)?,
                actuation: mode1_time(
                    c,
                    &key("mode1.actuation_time_s"),
                    m.actuation_time_s,
                    false,
                    60.0,
                )?,
                hold: mode1_time(c, &key("mode1.hold_time_s"), m.hold_time_s, true, 600.0)?,
            },
        )
    } else if let Some(t) = &e.track {
        (t.direction, track_settings(c, &key, t, p_max)?)
    } else {
        let m = e.mode2.as_ref().expect("one of four");
        if m.cycles == 0 || m.cycles > 10_000 {
            return Err(c.err(&key("mode2.cycles"), m.cycles, "must lie in [1, 10000]"));
        }
        (
            m.direction,
            Settings::Mode2 {
                p_init: p_init(c, &key("mode2.p_init_bar_abs"), m.p_init_bar_abs, p_max)?,
                frequency: mode2_frequency(
                    c,
                    &key("mode2.frequency_hz"),
                    m.frequency_hz,
                    m.cycles,
                )?,
                cycles: m.cycles,
            },
        )
    };
    Ok(chosen)
}

/// The longest exercise repetition, s: an hour.
pub(super) const MAX_REPETITION_S: f64 = 3600.0;

/// A mode-2 frequency at `key` (Hz, up to 20) whose `cycles` last at most an hour.
pub(super) fn mode2_frequency(
    c: &Check,
    key: &str,
    hz: f64,
    cycles: u32,
) -> Result<f64, TherapyError> {
    let f = c.range(key, hz, 0.0, false, 20.0, "Hz")?;
    let lasts = f64::from(cycles) / f;
    if lasts > MAX_REPETITION_S {
        return Err(c.err(
            key,
            hz,
            format!(
                "gives {cycles} cycles lasting {lasts:.3e} s; a repetition lasts at most {MAX_REPETITION_S} s: at least {:.3e} Hz",
                f64::from(cycles) / MAX_REPETITION_S
            ),
        ));
    }
    Ok(f)
}

/// A mode-1 time at `key` (s): `zero` allows 0, else at least `pamexo_scenario`'s shortest
/// time (1 µs); at most `max`.
pub(super) fn mode1_time(
    c: &Check,
    key: &str,
    v: f64,
    zero: bool,
    max: f64,
) -> Result<f64, TherapyError> {
    let t = c.range(key, v, 0.0, zero, max, "s")?;
    if t > 0.0 && t < pamexo_scenario::compile::MIN_TIME_S {
        return Err(c.err(
            key,
            v,
            format!(
                "must be {}at least {:e} s, at most {max} s",
                if zero { "0 or " } else { "" },
                pamexo_scenario::compile::MIN_TIME_S
            ),
        ));
    }
    Ok(t)
}

/// An initial pressure at `key`, bar abs, up to the patient's maximum `p_max`; in Pa abs.
pub(super) fn p_init(c: &Check, key: &str, bar: f64, p_max: f64) -> Result<f64, TherapyError> {
    let p = c.range(
        key,
        bar,
        1.0,
        false,
        p_max,
        "bar abs (up to the patient's maximum)",
    )?;
    Ok(p * 1e5)
}

/// Checks `[[fault]]` number `j` (0-based): its time and its kind's keys.
pub(super) fn fault(c: &Check, (j, fs): (usize, &FaultSpec)) -> Result<Fault, TherapyError> {
    let key = |k: &str| format!("fault[{j}].{k}");
    let at = c.range(&key("at_s"), fs.at_s, 0.0, true, 1e6, "s")?;
    let muscle = || -> Result<usize, TherapyError> {
        let m = fs.muscle.as_deref().ok_or_else(|| {
            c.err(
                &key("muscle"),
                "(missing)",
                format!(
                    "required for kind = {:?}: one of {}",
                    fs.kind,
                    MUSCLES.join(", ")
                ),
            )
        })?;
        MUSCLES.iter().position(|x| *x == m).ok_or_else(|| {
            c.err(
                &key("muscle"),
                format!("{m:?}"),
                format!("must be one of {}", MUSCLES.join(", ")),
            )
        })
    };
    let dof = || -> Result<usize, TherapyError> {
        match fs.dof.as_deref() {
            Some("fe") => Ok(0),
            Some("ru") => Ok(1),
            other => Err(c.err(
                &key("dof"),
                format!("{other:?}"),
                "must be \"fe\" or \"ru\"",
            )),
        }
    };
    let kind = match fs.kind.as_str() {
        "valve_stuck_open" => FaultKind::ValveStuckOpen(muscle()?),
        "valve_stuck_closed" => FaultKind::ValveStuckClosed(muscle()?),
        "supply_jump" => FaultKind::SupplyJump(c.range(&key("supply_bar_abs"), fs.supply_bar_abs.unwrap_or(f64::NAN), 1.0, false, 12.0, "bar abs")? * 1e5),
        "leak" => FaultKind::Leak(muscle()?, c.range(&key("leak_area_mm2"), fs.leak_area_mm2.unwrap_or(f64::NAN), 0.0, false, crate::MAX_LEAK_MM2, "mm²: the largest leak of the device's fault model, which the supervisor is shown to hold (docs/therapy.md, \"Leaks\")")? * 1e-6),
        "angle_sensor_frozen" => FaultKind::AngleSensorFrozen(dof()?),
        "angle_sensor_nan" => FaultKind::AngleSensorNan(dof()?),
        "shutoff_stuck" => FaultKind::ShutoffStuck,
        "dump_stuck" => FaultKind::DumpStuck,
        "spasm" => FaultKind::Spasm(dof()?, c.range(&key("torque_n_m"), fs.torque_n_m.unwrap_or(f64::NAN), -20.0, false, 20.0, "N m")?, c.range(&key("duration_s"), fs.duration_s.unwrap_or(f64::NAN), 0.0, false, 60.0, "s")?),
        other => return Err(c.err(&key("kind"), format!("{other:?}"), "must be one of valve_stuck_open, valve_stuck_closed, supply_jump, leak, angle_sensor_frozen, angle_sensor_nan, spasm, shutoff_stuck, dump_stuck")),
    };
    Ok(Fault { at, kind })
}

impl Protocol {
    /// Parses and checks a protocol; `origin` names it; `base_dir` resolves a profile path.
    pub fn parse(
        text: &str,
        origin: &str,
        base_dir: Option<&std::path::Path>,
    ) -> Result<Self, TherapyError> {
        let f: ProtocolFile = parse_toml(text, origin)?;
        let c = Check { origin };
        let s = &f.session;
        let profile = session_profile(&c, s, base_dir)?;
        let period = c.range(
            "session.period_ms",
            s.period_ms,
            PERIOD_RANGE.0 * 1e3,
            true,
            PERIOD_RANGE.1 * 1e3,
            "ms (the supervisor's allowed periods)",
        )? * 1e-3;
        let precharge = c.range("session.precharge_s", s.precharge_s, 0.0, true, 60.0, "s")?;
        let settle = c.range("session.settle_s", s.settle_s, 0.0, true, 60.0, "s")?;
        if f.exercise.is_empty() {
            return Err(c.err(
                "exercise",
                "[]",
                "a protocol needs at least one [[exercise]]",
            ));
        }
        let exercises = f
            .exercise
            .iter()
            .enumerate()
            .map(|je| exercise(&c, &profile, je, origin))
            .collect::<Result<Vec<_>, _>>()?;
        let faults = f
            .fault
            .iter()
            .enumerate()
            .map(|jf| fault(&c, jf))
            .collect::<Result<Vec<_>, _>>()?;
        let protocol = Protocol {
            profile,
            period,
            pacing: s.pacing,
            precharge,
            settle,
            exercises,
            faults,
        };
        if protocol.duration() > MAX_SESSION_S {
            return Err(c.err(
                "exercise",
                format!("{:.0} s of plant time", protocol.duration()),
                format!(
                    "a protocol of at most {MAX_SESSION_S:.0} s (one hour: a therapy session lasts 30 to 60 minutes; split a longer program into sessions): fewer repetitions, shorter rests or fewer exercises"
                ),
            ));
        }
        let periods = protocol.duration() / period;
        if periods > MAX_PERIODS {
            return Err(c.err(
                "session.period_ms",
                s.period_ms,
                format!(
                    "the protocol runs {:.0} s of plant time, {periods:.2e} periods at this period; at most {MAX_PERIODS:.0e} periods are allowed (shorten the protocol or lengthen the period)",
                    protocol.duration()
                ),
            ));
        }
        Ok(protocol)
    }

    /// Plant time of the whole protocol without a trip, s.
    pub fn duration(&self) -> f64 {
        let reps: f64 = self
            .exercises
            .iter()
            .map(|e| {
                e.repetitions as f64 * (self.precharge + e.settings.schedule_length() + e.rest)
            })
            .sum();
        reps + self.settle
    }

    /// Loads a protocol from a file or `example`.
    pub fn load(arg: &str) -> Result<Self, TherapyError> {
        let (text, origin, file) = read_arg(
            arg,
            |a| (a == "example").then_some(EXAMPLE_PROTOCOL),
            "`example` for the shipped protocol",
        )?;
        Protocol::parse(
            &text,
            &origin,
            if file {
                std::path::Path::new(arg).parent()
            } else {
                None
            },
        )
    }
}

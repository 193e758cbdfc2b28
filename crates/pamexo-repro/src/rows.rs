//! The paper's rows computed from the experiments' readings, one function per row of
//! `data/paper-results.toml` (version 2), each named after and citing its row id. Values come
//! in the order of the row's inputs (t_a = 1.5, 1, 0.5, 0.3 s; 0.5, 5, 15 Hz).

use crate::experiments::TORQUE_LIMIT_N_M;
use crate::experiments::{Measurements, Mode1Run, Mode2Run, PairReadings};

/// pamexo's value(s) of row `id`, or None when the row is not a value row or its experiments
/// have not run.
pub fn value(id: &str, m: &Measurements) -> Option<Vec<f64>> {
    let v = match id {
        "mode1.active.p_end_discharge" => mode1_active_p_end_discharge(m),
        "mode1.active.p_end_charge" => mode1_active_p_end_charge(m),
        "mode1.blocked.p_min" => mode1_blocked_p_min(m),
        "mode1.blocked.p_end_charge" => mode1_blocked_p_end_charge(m),
        "mode1.fe.angle_end_discharge" => mode1_fe_angle_end_discharge(m),
        "mode1.ru.angle_end_discharge" => mode1_ru_angle_end_discharge(m),
        "mode1.fe.max_force_difference" => vec![mode1_fe_max_force_difference(m)?],
        "mode1.fe.max_torque" => vec![mode1_fe_max_torque(m)?],
        "mode1.ru.max_force_difference" => vec![mode1_ru_max_force_difference(m)?],
        "mode1.ru.max_torque" => vec![mode1_ru_max_torque(m)?],
        "mode1.fe.eq11_vs_eq8_max_steady_state_error" => {
            vec![mode1_fe_eq11_vs_eq8_max_steady_state_error(m)?]
        }
        "mode2.fe.angle_amplitude" => mode2_fe_angle_amplitude(m)?,
        "mode2.max_pressure" => mode2_max_pressure(m)?,
        "mode2.fe.max_force_difference" => mode2_fe_max_force_difference(m)?,
        "mode2.fe.min_force_difference_at_limits_0p5hz" => {
            vec![mode2_fe_min_force_difference_at_limits_0p5hz(m)?]
        }
        "control.max_error_eq8" => vec![m.control.as_ref()?.error_eq8],
        "control.max_error_eq11" => vec![m.control.as_ref()?.error_eq11],
        _ => return None,
    };
    (!v.is_empty()).then_some(v)
}

fn per_timing(m: &Measurements, f: impl Fn(&Mode1Run) -> f64) -> Vec<f64> {
    m.mode1.iter().map(f).collect()
}

fn largest(m: &Measurements, f: impl Fn(&PairReadings) -> f64, fe: bool) -> Option<f64> {
    m.mode1
        .iter()
        .map(|r| f(if fe { &r.fe } else { &r.ru }))
        .reduce(f64::max)
}

fn per_frequency(m: &Measurements, f: impl Fn(&Mode2Run) -> f64) -> Option<Vec<f64>> {
    m.mode2.iter().map(|r| r.as_ref().map(&f)).collect()
}

/// `mode1.active.p_end_discharge`: the active (upper) muscle's pressure at t = t_a, bar abs.
pub fn mode1_active_p_end_discharge(m: &Measurements) -> Vec<f64> {
    per_timing(m, |r| r.fe.active_end_discharge)
}

/// `mode1.active.p_end_charge`: the active muscle's pressure at the end of re-charging
/// (t = 2 t_a + t_hold), bar abs.
pub fn mode1_active_p_end_charge(m: &Measurements) -> Vec<f64> {
    per_timing(m, |r| r.fe.active_end_charge)
}

/// `mode1.blocked.p_min`: the blocked (lower) muscle's pressure at the end of the active
/// muscle's discharging, bar abs.
pub fn mode1_blocked_p_min(m: &Measurements) -> Vec<f64> {
    per_timing(m, |r| r.fe.blocked_end_discharge)
}

/// `mode1.blocked.p_end_charge`: the blocked muscle's pressure at the end of the active
/// muscle's re-charging, bar abs.
pub fn mode1_blocked_p_end_charge(m: &Measurements) -> Vec<f64> {
    per_timing(m, |r| r.fe.blocked_end_charge)
}

/// `mode1.fe.angle_end_discharge`: the flexion/extension angle's extreme between the start of
/// discharge and the start of re-charge, degrees.
pub fn mode1_fe_angle_end_discharge(m: &Measurements) -> Vec<f64> {
    per_timing(m, |r| r.fe.angle_extreme)
}

/// `mode1.ru.angle_end_discharge`: the radial/ulnar angle's extreme over the same window,
/// degrees.
pub fn mode1_ru_angle_end_discharge(m: &Measurements) -> Vec<f64> {
    per_timing(m, |r| r.ru.angle_extreme)
}

/// `mode1.fe.max_force_difference`: the largest |F1 - F2| over the four timings, N.
pub fn mode1_fe_max_force_difference(m: &Measurements) -> Option<f64> {
    largest(m, |p| p.max_force_difference, true)
}

/// `mode1.fe.max_torque`: the torque of that force difference, N·m.
pub fn mode1_fe_max_torque(m: &Measurements) -> Option<f64> {
    largest(m, |p| p.max_torque, true)
}

/// `mode1.ru.max_force_difference`: the largest radial/ulnar |F1 - F2| over the timings, N.
pub fn mode1_ru_max_force_difference(m: &Measurements) -> Option<f64> {
    largest(m, |p| p.max_force_difference, false)
}

/// `mode1.ru.max_torque`: its torque, N·m.
pub fn mode1_ru_max_torque(m: &Measurements) -> Option<f64> {
    largest(m, |p| p.max_torque, false)
}

/// `mode1.fe.eq11_vs_eq8_max_steady_state_error`: the largest |Eq. (11) - Eq. (8)| of the
/// settled angles after discharge and after charge over the four timings, degrees.
pub fn mode1_fe_eq11_vs_eq8_max_steady_state_error(m: &Measurements) -> Option<f64> {
    m.eq11
        .iter()
        .map(|r| (r.eq11.0 - r.eq8.0).abs().max((r.eq11.1 - r.eq8.1).abs()))
        .reduce(f64::max)
}

/// `mode2.fe.angle_amplitude`: half the peak-to-peak flexion/extension angle over the last full
/// period, per frequency, degrees.
pub fn mode2_fe_angle_amplitude(m: &Measurements) -> Option<Vec<f64>> {
    per_frequency(m, |r| r.amplitude)
}

/// `mode2.max_pressure`: the largest muscle pressure over the last full period, bar abs.
pub fn mode2_max_pressure(m: &Measurements) -> Option<Vec<f64>> {
    per_frequency(m, |r| r.max_pressure)
}

/// `mode2.fe.max_force_difference`: the largest |F1 - F2| over the last full period, per
/// frequency, N.
pub fn mode2_fe_max_force_difference(m: &Measurements) -> Option<Vec<f64>> {
    per_frequency(m, |r| r.max_force_difference)
}

/// `mode2.fe.min_force_difference_at_limits_0p5hz`: the mean |F1 - F2| over the plateaus of
/// the last full period at 0.5 Hz (both pressures within 0.05 bar of their limits), N.
pub fn mode2_fe_min_force_difference_at_limits_0p5hz(m: &Measurements) -> Option<f64> {
    Some(m.mode2[0].as_ref()?.plateau_force_difference)
}

/// A trend's verdict and what was measured.
pub type Verdict = (bool, String);

/// The verdict of trend `id`, or None when it is not a trend this module knows.
pub fn trend(id: &str, m: &Measurements) -> Option<Verdict> {
    match id {
        "mode1.pressure_change_discharge_exceeds_charge" => {
            Some(mode1_pressure_change_discharge_exceeds_charge(m))
        }
        "mode1.ru.pressures_equal_fe" => Some(mode1_ru_pressures_equal_fe(m)),
        "mode1.ru.max_force_difference_rises_with_p_init" => {
            Some(mode1_ru_max_force_difference_rises_with_p_init(m))
        }
        "torque_range" => Some(torque_range(m)),
        _ => None,
    }
}

/// Allowance of the pressure comparisons of the trends, bar.
pub const TIE_BAR: f64 = 0.15;

/// Whether Fig. 19's criterion allows a tie at timing `ta` (the paper's own 1.5 s values are a
/// tie, 5 bar each); elsewhere discharging must change the pressure more by `TIE_BAR`.
pub fn fig19_is_tie(ta: f64) -> bool {
    ta == 1.5
}

/// The largest torque of either DOF over the last full period of the mode-2 runs that have
/// run (the window of every mode-2 reading), N·m.
pub fn mode2_max_torque(m: &Measurements) -> f64 {
    m.mode2
        .iter()
        .flatten()
        .map(|r| r.max_torque)
        .fold(0.0f64, f64::max)
}

/// `mode1.pressure_change_discharge_exceeds_charge` (Fig. 19): discharge change >= charge
/// change - 0.15 bar at every timing, and larger by more than 0.15 bar at 1, 0.5 and 0.3 s.
pub fn mode1_pressure_change_discharge_exceeds_charge(m: &Measurements) -> Verdict {
    let mut holds = m.mode1.len() == 4;
    let mut detail = Vec::new();
    for r in &m.mode1 {
        let d = r.fe.p0 - r.fe.active_end_discharge;
        let c = r.fe.active_end_charge - r.fe.active_end_discharge;
        let strict = !fig19_is_tie(r.ta);
        holds &= d >= c - TIE_BAR && (!strict || d > c + TIE_BAR);
        detail.push(format!(
            "t_a {} s: discharge {d:.2} bar, charge {c:.2} bar",
            r.ta
        ));
    }
    (holds, detail.join("; "))
}

/// `mode1.ru.pressures_equal_fe` (Fig. 18): at every timing the four mode-1 pressures of the
/// radial/ulnar pair lie within 0.15 bar of the flexion/extension ones.
pub fn mode1_ru_pressures_equal_fe(m: &Measurements) -> Verdict {
    let four = |p: &PairReadings| {
        [
            p.active_end_discharge,
            p.active_end_charge,
            p.blocked_end_discharge,
            p.blocked_end_charge,
        ]
    };
    let worst = m
        .mode1
        .iter()
        .flat_map(|r| {
            four(&r.fe)
                .into_iter()
                .zip(four(&r.ru))
                .map(|(a, b)| (a - b).abs())
        })
        .fold(0.0f64, f64::max);
    (
        m.mode1.len() == 4 && worst <= TIE_BAR,
        format!("largest |radial/ulnar - flexion/extension| pressure difference {worst:.3} bar (allowed {TIE_BAR})"),
    )
}

/// `mode1.ru.max_force_difference_rises_with_p_init` (Fig. 21): from each P_init to the next,
/// the largest force difference, torque and angle range all increase strictly.
pub fn mode1_ru_max_force_difference_rises_with_p_init(m: &Measurements) -> Verdict {
    let p = &m.p_init;
    let rising =
        |f: fn(&crate::experiments::PInitRun) -> f64| p.windows(2).all(|w| f(&w[1]) > f(&w[0]));
    let holds = p.len() == 7
        && rising(|r| r.max_force_difference)
        && rising(|r| r.max_torque)
        && rising(|r| r.angle_range);
    let detail = p
        .iter()
        .map(|r| {
            format!(
                "{} bar: {:.2} N, {:.3} N m, {:.2} deg",
                r.p_init, r.max_force_difference, r.max_torque, r.angle_range
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    (holds, detail)
}

/// `torque_range` (Sect. 7.4): the largest torque over the last full period of the mode-2
/// runs lies in 2.7-3.3 N·m, and no experiment (mode 1, the P_init sweep, Eq. (11) against
/// (8), mode 2 from its start, the controller) exceeds 4 N·m at any instant.
pub fn torque_range(m: &Measurements) -> Verdict {
    let mode2 = mode2_max_torque(m);
    let all = m.largest_torque();
    let each = m
        .largest_torques()
        .iter()
        .map(|(e, t)| format!("{e} {t:.2}"))
        .collect::<Vec<_>>()
        .join(", ");
    (
        (2.7..=3.3).contains(&mode2)
            && m.holds_torque_limit()
            && m.mode2.iter().all(Option::is_some),
        format!("largest torque over the last period of the mode-2 runs {mode2:.2} N m (2.7-3.3 wanted); over every experiment {all:.2} N m (limit {TORQUE_LIMIT_N_M}: {each})"),
    )
}
